"""Building the ``avoidance:`` section of a scenario (docs/theory.md §10).

Every agent needs collision geometry from a URDF: arms (model type ``urdf``)
use their Pinocchio collision model, wheeled bases (``urdf_wheeled``) their
URDF's pieces rigidly attached to the base. Built-in models without a URDF
have no geometry, and a scenario with avoidance refuses them rather than
inventing a disc.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..batching import Unstackable, stack
from ..collision.avoidance import Avoidance
from ..collision.distance import make_backend
from ..collision.geometry import (
    AgentGeometry,
    MappedGeometry,
    PinocchioGeometry,
    PlanarBodyGeometry,
)
from ..collision.reciprocal import ReciprocalShaping, footprint_disc
from ..exceptions import ConfigurationError, NotFound
from ..models.pinocchio_model import PinocchioModel
from ..potentials.repulsive_potential import RepulsionPotential, RepulsivePotential
from ..robots import load_robot
from ..simulation import Agent
from .schema import AvoidanceSpec, GeometrySpec


def _mapped(
    agent: Agent, spec: GeometrySpec, field: str, backend: object, base_dir: Path
) -> AgentGeometry:
    """Geometry of a URDF whose listed joints are the model's coordinates."""
    path = Path(spec.urdf)
    robot = load_robot(str(path if path.is_absolute() else base_dir / path), field=f"{field}.urdf")
    model = agent.model
    if len(spec.joints) != model.n:
        raise ConfigurationError(
            f"{field}.joints",
            f"{len(spec.joints)} joints for a model with {model.n} coordinates "
            f"({', '.join(model.coordinate_names)})",
            "name one URDF joint per coordinate, in the order of q",
        )
    index = []
    for name in spec.joints:
        if not robot.model.existJointName(name):
            raise NotFound(f"{field}.joints", "joint", name, robot.joint_names)
        joint = robot.model.joints[robot.model.getJointId(name)]
        if joint.nq != 1 or joint.nv != 1:
            raise ConfigurationError(
                f"{field}.joints", f"joint '{name}' has {joint.nq} coordinates; use 1-dof joints"
            )
        index.append(joint.idx_q)
    return MappedGeometry(robot.model, robot.collision_model, index, backend, field)  # type: ignore[arg-type]


def _geometry(
    agent: Agent, field: str, backend: object, templates: dict[str, PlanarBodyGeometry]
) -> AgentGeometry:
    model = agent.model
    if isinstance(model, PinocchioModel):
        robot = model.robot
        return PinocchioGeometry(robot.model, robot.collision_model, backend, field)  # type: ignore[arg-type]
    source = getattr(model, "urdf_source", None)
    if source is not None:
        # Robots of one URDF share their (immutable) pieces: load it once.
        if source not in templates:
            templates[source] = PlanarBodyGeometry(
                load_robot(source, field=field),
                backend,
                field,  # type: ignore[arg-type]
            )
        return copy.copy(templates[source])
    raise ConfigurationError(
        field,
        f"agent '{agent.name}' ({model.describe()}) has no collision geometry, "
        "and avoidance needs every agent's",
        "use model type 'urdf' or 'urdf_wheeled' (a URDF with <collision> elements), give "
        f"avoidance.agents.{agent.name}.geometry, or remove the avoidance section",
    )


def _reciprocal(
    spec: AvoidanceSpec,
    agents: Sequence[Agent],
    geometries: Sequence[AgentGeometry],
    wheeled: Sequence[bool],
    control_rate: float | None,
) -> ReciprocalShaping:
    """The shaped ORCA reference of the wheeled agents that have a planar goal (§10.11).

    Raises:
        ConfigurationError: no such agent, or one whose law has no
            ``goal_force_limit`` (the shaping force is bounded by it).
    """
    settings = spec.reciprocal
    if settings is None or control_rate is None:
        raise ValueError("reciprocal needs its settings and a control rate")  # caller checks
    planar = [i for i, g in enumerate(geometries) if isinstance(g, PlanarBodyGeometry)]
    rows, goals, damping, limits = [], [], [], []
    for i in planar:
        controller = agents[i].controller
        goal = getattr(controller, "goal_s", None)
        if not wheeled[i] or goal is None or np.size(goal) != 2:
            continue
        if getattr(controller, "goal_force_limit", None) is None:
            raise ConfigurationError(
                f"agents[{i}].controller.goal_force_limit",
                "avoidance.reciprocal shapes the goal force, which must be bounded",
                "set goal_force_limit, e.g. B_s × 0.9 m/s (the law's top speed × damping)",
            )
        model = agents[i].model
        law: Any = controller  # a pcd_ida_pbc law (it has a goal force limit)
        B = law.reduced_damping(model.reduce(np.zeros(model.n), np.zeros(model.n - model.k)))
        rows.append(i)
        goals.append(law.goal_potential)
        damping.append(float(B[0, 0]))
        limits.append(float(law.goal_force_limit))
    if not rows:
        raise ConfigurationError(
            "avoidance.reciprocal",
            "no agent is a reacting wheeled base with a planar goal (pcd_ida_pbc with goal.s)",
            "remove reciprocal, or give the wheeled agents pcd_ida_pbc controllers",
        )
    try:
        goal = stack(goals)
    except Unstackable as error:
        raise ConfigurationError(
            "avoidance.reciprocal",
            "the shaped agents' goal potentials differ in structure",
            "give every wheeled agent the same kind of pcd_ida_pbc goal",
        ) from error
    discs = [footprint_disc(geometries[i]) for i in planar]
    radius = [r + 0.5 * spec.safety_margin + settings.inflation for _, r in discs]
    return ReciprocalShaping(
        rows,
        goal,
        np.array(damping),
        np.array(limits),
        np.array(radius),
        np.array([c for c, _ in discs]),
        planar,
        settings.time_horizon,
        settings.neighbour_distance,
        settings.neighbours,
        settings.tie_break,
        1.0 / float(control_rate),
    )


def build_avoidance(
    spec: AvoidanceSpec,
    agents: Sequence[Agent],
    base_dir: Path | None = None,
    control_rate: float | None = None,
) -> Avoidance:
    """The sensing layer of a scenario, with each reacting controller's repulsion attached.

    ``control_rate`` [Hz] is the scenario's (``steering_limit: auto`` needs it).

    Raises:
        ConfigurationError: an unknown agent name, an influence distance not
            above the safety margin, or an agent without collision geometry.
    """
    names = [agent.name for agent in agents]
    for name in spec.agents:
        if name not in names:
            raise ConfigurationError(
                f"avoidance.agents.{name}", f"no agent is named '{name}'", f"use one of {names}"
            )
    for k, pair in enumerate(spec.exclude):
        if len(pair) != 2 or pair[0] == pair[1]:
            raise ConfigurationError(
                f"avoidance.exclude[{k}]", f"a pair of two different agent names, got {pair}"
            )
        for name in pair:
            if name not in names:
                raise ConfigurationError(
                    f"avoidance.exclude[{k}]", f"no agent is named '{name}'", f"use one of {names}"
                )
    if spec.steering_limit is not None:
        if spec.steering_limit == "auto" and control_rate is None:
            raise ConfigurationError(
                "avoidance.steering_limit",
                "'auto' derives the limit from the control period, but the run is continuous",
                "set control_rate, or give the limit in newtons",
            )
        if spec.steering_limit != "auto" and not (
            np.isfinite(float(spec.steering_limit)) and float(spec.steering_limit) > 0.0
        ):
            raise ConfigurationError(
                "avoidance.steering_limit",
                f"must be a positive number of newtons or 'auto', got {spec.steering_limit}",
                "e.g. auto, or 15.0",
            )
    if spec.reciprocal is not None and control_rate is None:
        raise ConfigurationError(
            "avoidance.reciprocal",
            "the shaped reference is computed and its tank charged once per control sample, "
            "and the run is continuous",
            "set control_rate, or remove reciprocal",
        )
    if spec.reciprocal is not None and spec.circulation is not None:
        raise ConfigurationError(
            "avoidance.reciprocal",
            "reciprocal and circulation both draw on the agents' energy tanks",
            "use one of them (remove circulation or reciprocal)",
        )
    if spec.circulation is not None and control_rate is None:
        raise ConfigurationError(
            "avoidance.circulation",
            "the energy tank is charged once per control sample, and the run is continuous",
            "set control_rate, or remove circulation",
        )
    backend = make_backend(spec.backend, field="avoidance.backend")
    fields, geometries, reacting = [], [], []
    templates: dict[str, PlanarBodyGeometry] = {}
    for i, agent in enumerate(agents):
        override = spec.agents.get(agent.name)
        where = f"avoidance.agents.{agent.name}" if override is not None else "avoidance"
        gain = spec.gain if override is None or override.gain is None else override.gain
        rho_0 = (
            spec.influence_distance
            if override is None or override.influence_distance is None
            else override.influence_distance
        )
        velocity = spec.velocity_dependent
        if override is not None and override.velocity_dependent is not None:
            velocity = override.velocity_dependent
        if rho_0 <= spec.safety_margin:
            raise ConfigurationError(
                f"{where}.influence_distance",
                f"ρ₀ = {rho_0} m is not above the safety margin {spec.safety_margin} m, so the "
                "field would only push once the margin is already broken",
                "make influence_distance larger than avoidance.safety_margin",
            )
        fields.append(
            RepulsivePotential(
                gain,
                rho_0,
                None if velocity is None else velocity.max_deceleration,
                min_distance=min(1e-3, 0.5 * rho_0),
                field=where,
                steering_force=spec.steering_force,
            )
        )
        if override is not None and override.geometry is not None:
            where_geometry = f"avoidance.agents.{agent.name}.geometry"
            geometries.append(
                _mapped(agent, override.geometry, where_geometry, backend, base_dir or Path.cwd())
            )
        else:
            geometries.append(_geometry(agent, f"agents[{i}].model", backend, templates))
        reacting.append(spec.enabled and (override is None or override.react))
    circulating = [
        reacting[i]
        and getattr(agent.controller, "wheeled_avoidance", False)
        and isinstance(geometries[i], PlanarBodyGeometry)
        for i, agent in enumerate(agents)
    ]
    reciprocal = None
    if spec.reciprocal is not None and spec.enabled:  # disabled: nobody reacts
        reciprocal = _reciprocal(spec, agents, geometries, circulating, control_rate)
        circulating = [False] * len(agents)
    tank = spec.circulation.tank if spec.circulation is not None else None
    if reciprocal is not None and spec.reciprocal is not None:
        tank = spec.reciprocal.tank
    avoidance = Avoidance(
        names,
        geometries,
        fields,
        backend,
        safety_margin=spec.safety_margin,
        exclude=[(a, b) for a, b in spec.exclude],
        report_distance=spec.report_distance,
        circulation=0.0 if spec.circulation is None else spec.circulation.gain,
        tank_energy=0.0 if tank is None else tank,
        circulating=circulating,
        reciprocal=reciprocal,
    )
    repulsions: list[RepulsionPotential | None] = []
    for i, agent in enumerate(agents):
        if not reacting[i]:
            repulsions.append(None)
            continue
        repulsion = RepulsionPotential(
            geometries[i].n, provider=avoidance.make_provider(i), source=avoidance, row=i
        )
        if spec.steering_rotation and getattr(agent.controller, "wheeled_avoidance", False):
            c, s = np.cos(spec.steering_rotation), np.sin(spec.steering_rotation)
            repulsion.steering.rotation = np.array([[c, -s], [s, c]])
        override = spec.agents.get(agent.name)
        # The section's γ applies to the agents that have a turn rate to couple
        # (wheeled); a per-agent γ on any other agent is an error of the file.
        wheeled = getattr(agent.controller, "wheeled_avoidance", False)
        gyroscopic = spec.gyroscopic if wheeled else 0.0
        if override is not None and override.gyroscopic is not None:
            gyroscopic = override.gyroscopic
        field_i = fields[i]
        # U at half the influence distance: where the gyroscopic term is fully on.
        reference = 0.5 * field_i.gain / field_i.influence_distance**2
        limit = None
        if spec.steering_limit is not None and wheeled:
            if not hasattr(agent.controller, "heading_limit"):
                raise ConfigurationError(
                    "avoidance.steering_limit",
                    f"agent '{agent.name}': its law ({agent.controller.describe()}) has no "
                    "saturated steering term; pcd_ida_pbc has",
                    "remove steering_limit, or give this agent a pcd_ida_pbc controller",
                )
            limit = (
                agent.controller.heading_limit(1.0 / float(control_rate))
                if spec.steering_limit == "auto"
                else float(spec.steering_limit)
            )
        try:
            if limit is None:
                agent.controller.attach_repulsion(repulsion, gyroscopic, reference)
            else:
                agent.controller.attach_repulsion(
                    repulsion, gyroscopic, reference, steering_limit=limit
                )
        except ConfigurationError as error:
            # A setting of this agent's avoidance (γ) is named where it was set;
            # a law that cannot react at all, by its controller.
            where = f"agents[{i}].controller"
            if error.field.startswith("avoidance."):
                where = f"avoidance.agents.{agent.name}.{error.field.removeprefix('avoidance.')}"
            raise ConfigurationError(where, error.problem, error.fix) from None
        repulsions.append(repulsion)
    avoidance.repulsions = repulsions
    return avoidance
