"""Scenario files → library objects.

The YAML is a thin layer over the library API: every key maps to an argument
of a model, a controller or :class:`~nhpbc.simulation.SimulationOptions`.
Every error is raised as :class:`~nhpbc.exceptions.ConfigurationError`
naming the YAML field, e.g. ``agents[0].controller.Q_s``.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from ..collision.avoidance import Avoidance
from ..controllers import (
    BranchSwitch,
    Controller,
    IdaPbcController,
    ManipulatorController,
    PbscController,
    PbscSwitching,
    PcdController,
    StallEscape,
)
from ..controllers.cart_pendulum_controller import CartPendulumController
from ..controllers.pvtol_controller import PvtolController
from ..exceptions import ConfigurationError, NotFound, NotInPcdClass
from ..models import (
    ConstrainedModel,
    DifferentialDriveModel,
    DifferentialDriveParameters,
    KnifeEdgeModel,
    KnifeEdgeParameters,
    PcdModel,
    PinocchioModel,
)
from ..models.actuator_limits import ActuatorLimits
from ..models.cart_pendulum import CartPendulumModel, CartPendulumParameters
from ..models.point_mass import PointMassModel
from ..models.pvtol import PvtolModel, PvtolParameters
from ..models.urdf_wheeled_model import UrdfWheeledModel, wheeled_body_inertia
from ..potentials.potential import ZeroPotential
from ..robots import load_robot, place_in_world, world_placement
from ..simulation import Agent, SimulationOptions
from ..team import (
    CommunicationGraph,
    CooperativeController,
    CooperativeVariable,
    CoordinateVariable,
    DesignVariable,
    Edge,
    FramePositionVariable,
    Leader,
    topology_edges,
)
from ..team.pcd_cooperative import PcdCooperativeController, axle_point_variable
from ..team.r_passive import RPassiveController
from . import limits
from .avoidance_builder import build_avoidance
from .collector import collector_paused
from .network_builder import NetworkPlan, build_network
from .schema import (
    AgentSpec,
    CartPendulumControllerSpec,
    CartPendulumSpec,
    ControllerSpec,
    DifferentialDriveSpec,
    GraphSpec,
    ManipulatorControllerSpec,
    ModelSpec,
    PassiveControllerSpec,
    PcdControllerSpec,
    PointMassSpec,
    PvtolControllerSpec,
    PvtolSpec,
    RPassiveControllerSpec,
    ScenarioSpec,
    TolerancesSpec,
    UrdfModelSpec,
    UrdfWheeledSpec,
)
from .yaml_errors import prefixed, read_text_file, read_yaml_mapping, renamed, translate


@dataclass
class Scenario:
    """A built scenario: agents, simulation options, and what counts as converged."""

    spec: ScenarioSpec
    agents: list[Agent]
    options: SimulationOptions
    tolerances: TolerancesSpec
    source: Path | None = None
    graph: CommunicationGraph | None = None
    avoidance: Avoidance | None = None
    network: NetworkPlan | None = None

    @property
    def name(self) -> str:
        """Scenario name (default output folder ``out/<name>``)."""
        return self.spec.name


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build a scenario file.

    Raises:
        NotFound: the file does not exist.
        ConfigurationError: the YAML is malformed or a field is invalid.
    """
    path = Path(path)
    if not path.is_file():
        error = NotFound("scenario", "file", str(path))
        raise renamed(error, fix="check the path; a relative path starts at the current folder")
    text = read_text_file(
        path,
        str(path),
        limits.MAX_FILE_BYTES,
        "a scenario is a few kilobytes; split it or use YAML aliases",
    )
    scenario = scenario_from_text(text, source=str(path), base_dir=path.parent)
    scenario.source = path
    return scenario


def scenario_from_text(
    text: str, source: str = "<string>", base_dir: str | Path | None = None
) -> Scenario:
    """Validate and build a scenario from YAML text.

    ``base_dir`` is where relative paths in it (URDF files) start; default
    the current folder.
    """
    with collector_paused():  # see nhpbc.io.collector
        data = read_yaml_mapping(text, source, "a scenario", "name, duration, agents, ...")
    return scenario_from_dict(data, base_dir)


def scenario_from_dict(data: dict[str, Any], base_dir: str | Path | None = None) -> Scenario:
    """Validate and build a scenario from a mapping (parsed YAML)."""
    limits.check_numbers(data)
    with collector_paused():  # see nhpbc.io.collector
        try:
            spec = ScenarioSpec.model_validate(data)
        except ValidationError as error:
            raise translate(error) from None
        return build_scenario(spec, base_dir)


def build_scenario(spec: ScenarioSpec, base_dir: str | Path | None = None) -> Scenario:
    """Build models, controllers and options from a validated spec."""
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    names = [agent.name for agent in spec.agents]
    for i, name in enumerate(names):
        if names.index(name) != i:
            raise ConfigurationError(
                f"agents[{i}].name",
                f"duplicate agent name '{name}' (also agents[{names.index(name)}].name)",
                "give every agent a unique name",
            )
    agents = [
        _build_agent(agent, f"agents[{i}]", base, spec.tolerances)
        for i, agent in enumerate(spec.agents)
    ]
    graph = None
    if spec.graph is not None:
        graph = build_team(spec.graph, agents, spec.agents)
    for i, agent in enumerate(agents):
        if isinstance(agent.controller, _PendingTeamLaw) and isinstance(
            spec.agents[i].controller, RPassiveControllerSpec
        ):
            raise ConfigurationError(
                f"agents[{i}].controller.type",
                f"agent '{agent.name}' runs the r_passive team law but is in no team",
                "name it in graph.edges, or use ida_pbc",
            )
        if isinstance(agent.controller, _PendingTeamLaw):
            raise ConfigurationError(
                f"agents[{i}].controller.goal.s",
                "required key is missing (only a team member in the graph may leave it out)",
                "add goal.s, or add the agent to the graph",
            )
        in_team = getattr(agent.controller, "cooperative", False)
        if not in_team and agent.controller.compute_goal_error(agent.q0) is None:
            raise ConfigurationError(
                f"agents[{i}].controller.goal",
                f"agent '{agent.name}' has no goal and is in no team: nothing would drive it",
                "give it a goal, or name it in graph.edges or graph.leaders",
            )
        if spec.agents[i].cooperative is not None and not in_team:
            raise ConfigurationError(
                f"agents[{i}].cooperative",
                f"agent '{agent.name}' is in no team, so its cooperative variable is unused",
                "remove the section, or name the agent in the graph",
            )
    try:
        options = SimulationOptions(
            duration=spec.duration,
            control_rate=spec.control_rate,
            log_rate=spec.log_rate,
            rtol=spec.integrator.rtol,
            atol=spec.integrator.atol,
            method=spec.integrator.method,
            substeps=spec.integrator.substeps,
            batch=spec.integrator.batch,
        )
    except ConfigurationError as error:
        # SimulationOptions names its arguments; all but substeps are top-level keys.
        raise renamed(
            error,
            {"substeps": "integrator.substeps", "integrator.batch": "integrator.batch"}.get(
                error.field
            ),
        ) from None
    limits.check_budget(spec, agents, options, spec.avoidance)
    if spec.control_rate is not None:
        steps = spec.duration * spec.control_rate
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            period = 1.0 / spec.control_rate
            raise ConfigurationError(
                "control_rate",
                f"duration {spec.duration} s is not a whole number of control periods "
                f"(1/{spec.control_rate} Hz = {period:.4g} s)",
                f"make duration a multiple of {period:.4g} s or change control_rate",
            )
    avoidance = None
    if spec.avoidance is not None:
        avoidance = build_avoidance(spec.avoidance, agents, base, spec.control_rate)
    network = None
    if spec.network is not None:
        network = build_network(spec.network, spec.graph, graph, agents, spec.control_rate)
    return Scenario(
        spec=spec,
        agents=agents,
        options=options,
        tolerances=spec.tolerances,
        graph=graph,
        avoidance=avoidance,
        network=network,
    )


class _PendingTeamLaw(Controller):
    """Placeholder for a wheeled team member until the graph is built."""

    def __init__(self, spec: AgentSpec, field: str) -> None:
        self.spec = spec
        self.field = field

    def compute_input(self, state: Any, mode: Any) -> Any:  # pragma: no cover - replaced
        raise RuntimeError("a wheeled team member was not given its team law")


def _cooperative_variable(agent: Agent, spec: AgentSpec, field: str) -> CooperativeVariable:
    """The z of an agent: from its design, its model, or its ``cooperative`` section."""
    controller = agent.controller
    design = getattr(controller, "design", None)
    coop = spec.cooperative
    if design is not None:
        if coop is not None:
            raise ConfigurationError(
                f"{field}.cooperative",
                "an underactuated agent uses its design's z, the one that keeps the network "
                "input matched (F^⊥ M_d M⁻¹ Ψ = 0); another z would not be",
                "remove the cooperative section",
            )
        return DesignVariable(design)
    if isinstance(agent.model, PointMassModel):
        return CoordinateVariable(agent.model.n, range(agent.model.n))
    if isinstance(agent.model, PinocchioModel) and coop is not None and coop.frame is not None:
        return FramePositionVariable(
            agent.model, coop.frame, coop.components, f"{field}.cooperative"
        )
    if isinstance(agent.model, PcdModel) and coop is not None and coop.point is not None:
        return axle_point_variable(agent.model, coop.point, f"{field}.cooperative")
    raise ConfigurationError(
        f"{field}.cooperative",
        f"agent '{agent.name}' ({agent.model.describe()}) has no cooperative variable",
        "give cooperative.frame (URDF arm) or cooperative.point (wheeled robot)",
    )


def build_team(
    spec: GraphSpec, agents: list[Agent], specs: list[AgentSpec], field: str = "graph"
) -> CommunicationGraph:
    """Graph from its spec; the agents in it get their team controllers (in place)."""
    by_name = {agent.name: agent for agent in agents}
    pairs: list[tuple[str, str, Any, Any, str]] = [
        (e.tail, e.head, e.weight, e.offset, f"{field}.edges[{i}]")
        for i, e in enumerate(spec.edges)
    ]
    for i, topology in enumerate(spec.topologies):
        where = f"{field}.topologies[{i}]"
        for name in topology.agents:
            if name not in by_name:
                raise NotFound(f"{where}.agents", "agent", name, list(by_name))
        for tail, head in topology_edges(topology.kind, topology.agents, f"{where}.kind"):
            pairs.append((tail, head, topology.weight, topology.offset, where))
    seen: dict[str, None] = {}  # the members in order of first mention
    for tail, head, _, _, where in pairs:
        for name in (tail, head):
            if name not in by_name:
                raise NotFound(where, "agent", name, list(by_name))
            seen[name] = None
    for i, leader in enumerate(spec.leaders):
        if leader.agent not in by_name:
            raise NotFound(f"{field}.leaders[{i}].agent", "agent", leader.agent, list(by_name))
        seen[leader.agent] = None
    members = list(seen)
    index = {agent.name: i for i, agent in enumerate(agents)}
    variables = {
        name: _cooperative_variable(by_name[name], specs[index[name]], f"agents[{index[name]}]")
        for name in members
    }
    dims = {name: variable.dim for name, variable in variables.items()}
    if len(set(dims.values())) > 1:
        listed = ", ".join(f"{name}: {dim}" for name, dim in dims.items())
        raise ConfigurationError(
            field, f"cooperative variables of different sizes ({listed})", "a team shares one ℓ"
        )
    dim = next(iter(dims.values()))

    def vector(value: Any, where: str) -> Any:
        return np.full(dim, value, dtype=float) if np.isscalar(value) else value

    edges = [Edge(t, h, w, vector(r, f"{where}.offset")) for t, h, w, r, where in pairs]
    leaders = [
        Leader(ld.agent, ld.gain, vector(ld.target, ""))  # type: ignore[arg-type]
        for ld in spec.leaders
    ]
    graph = CommunicationGraph(members, dim, edges, leaders, field, spec.require_connected)
    for name in spec.K_d:
        if name not in members:
            raise NotFound(f"{field}.K_d", "team agent", name, members)
    for name in members:
        agent = by_name[name]
        if (
            isinstance(agent.controller, _PendingTeamLaw)
            and name in spec.K_d
            and not isinstance(agent.controller.spec.controller, RPassiveControllerSpec)
        ):
            raise ConfigurationError(
                f"{field}.K_d.{name}",
                "K_d does not apply to a wheeled member (the network acts through its V_ds)",
                "damp it with the controller's reduced_damping or K_v",
            )
        if isinstance(agent.controller, _PendingTeamLaw) and isinstance(
            agent.controller.spec.controller, RPassiveControllerSpec
        ):
            agent.controller = _r_passive_law(
                agent, agent.controller, variables[name], graph, name, spec.K_d
            )
            continue
        if isinstance(agent.controller, _PendingTeamLaw):
            law_spec = agent.controller.spec.controller
            where = f"{agent.controller.field}.controller"
            assert isinstance(law_spec, PcdControllerSpec)
            try:
                agent.controller = PcdCooperativeController(
                    agent.model,  # type: ignore[arg-type]
                    graph.local_coupling(name),
                    variables[name],  # type: ignore[arg-type]
                    Q_r=law_spec.Q_r,
                    damping=law_spec.K_v,
                    reduced_damping=law_spec.reduced_damping,
                    M_ds=law_spec.M_ds,
                    M_dr=law_spec.M_dr,
                    goal_r=None if law_spec.goal is None else law_spec.goal.r,
                    Q_r_goal=law_spec.Q_r_goal,
                    switch=BranchSwitch(**law_spec.switch.model_dump()),
                    one_hop=spec.wheeled_law == "one_hop",
                    field=where,
                )
            except ConfigurationError as error:
                raise prefixed(error, where) from None
            continue
        agent.controller = CooperativeController(
            agent.controller,  # type: ignore[arg-type]
            variables[name],
            graph.local_coupling(name),
            spec.K_d.get(name, 0.0),
            field=f"{field}.K_d.{name}",
        )
    damped = [name for name in members if getattr(by_name[name].controller, "damper_coupling", 0)]
    if damped and len(damped) < len(members):
        others = [name for name in members if name not in damped]
        raise ConfigurationError(
            f"agents[{index[others[0]]}].controller.type",
            f"agents {damped} run r_passive and exchange r = ż + λz, agents {others} exchange z: "
            "one team cannot mix them",
            "give every team member type r_passive, or none",
        )
    return graph


def _r_passive_law(
    agent: Agent,
    pending: _PendingTeamLaw,
    variable: CooperativeVariable,
    graph: CommunicationGraph,
    name: str,
    K_d: Any,
) -> Controller:
    """The r-passivity law of a team arm (built with the graph: it needs the coupling)."""
    law_spec = pending.spec.controller
    assert isinstance(law_spec, RPassiveControllerSpec)
    where = f"{pending.field}.controller"
    if name in K_d:
        raise ConfigurationError(
            f"graph.K_d.{name}",
            "K_d does not apply to an r_passive member (γ damps its ż)",
            "set the controller's gamma instead",
        )
    if not isinstance(variable, FramePositionVariable):
        raise ConfigurationError(
            f"{pending.field}.cooperative", "r_passive needs cooperative.frame (an arm's frame)"
        )
    posture = law_spec.posture
    push = law_spec.singularity_push
    if law_spec.posture_weight is not None and posture is None:
        posture = list(agent.q0)
    try:
        return RPassiveController(
            agent.model,  # type: ignore[arg-type]
            variable,
            graph.local_coupling(name),
            lam=law_spec.lambda_,
            gamma=law_spec.gamma,
            kappa=law_spec.kappa,
            posture=posture,
            posture_weight=law_spec.posture_weight,
            push_threshold=push.threshold if push is not None else None,
            push_gain=push.gain if push is not None else 5.0,
            field=where,
        )
    except ConfigurationError as error:
        raise prefixed(error, where) from None


def build_model(
    spec: ModelSpec,
    field: str = "model",
    base_dir: Path | None = None,
) -> ConstrainedModel:
    """Model from its spec; relative URDF paths start at ``base_dir``."""
    if isinstance(spec, UrdfModelSpec):
        return _build_urdf_model(spec, field, base_dir or Path.cwd())
    if isinstance(spec, UrdfWheeledSpec):
        return _build_urdf_wheeled(spec, field, base_dir or Path.cwd())
    if isinstance(spec, PointMassSpec):
        return PointMassModel(spec.mass, spec.dim)
    if isinstance(spec, CartPendulumSpec):
        return _scoped(
            lambda: CartPendulumModel(
                CartPendulumParameters(length=spec.length, gravity=spec.gravity)
            ),
            field,
        )
    if isinstance(spec, PvtolSpec):
        return _scoped(
            lambda: PvtolModel(PvtolParameters(gravity=spec.gravity, epsilon=spec.epsilon)), field
        )
    try:
        if isinstance(spec, DifferentialDriveSpec):
            return DifferentialDriveModel(
                DifferentialDriveParameters(
                    mass=spec.mass,
                    inertia=spec.inertia,
                    com_offset=spec.com_offset,
                    com_lateral_offset=spec.com_lateral_offset,
                    wheel_radius=spec.wheel_radius,
                    half_track=spec.half_track,
                )
            )
        return KnifeEdgeModel(KnifeEdgeParameters(mass=spec.mass, inertia=spec.inertia))
    except ConfigurationError as error:
        raise prefixed(error, field) from None


def _build_urdf_model(spec: UrdfModelSpec, field: str, base_dir: Path) -> PinocchioModel:
    if (spec.urdf is None) == (spec.robot is None):
        raise ConfigurationError(
            f"{field}.urdf", "give exactly one of urdf (a file) and robot (a name)"
        )
    if spec.urdf is not None:
        path = Path(spec.urdf)
        source: str = str(path if path.is_absolute() else base_dir / path)
        where = f"{field}.urdf"
    else:
        source, where = str(spec.robot), f"{field}.robot"
    robot = load_robot(
        source, spec.locked_joints, field=where, locked_field=f"{field}.locked_joints"
    )
    place_in_world(robot, world_placement(spec.world.position, spec.world.yaw))
    return _scoped(lambda: PinocchioModel(robot, armature=spec.armature), field)


def _build_urdf_wheeled(spec: UrdfWheeledSpec, field: str, base_dir: Path) -> UrdfWheeledModel:
    path = Path(spec.urdf)
    source = str(path if path.is_absolute() else base_dir / path)
    body = wheeled_body_inertia(source, spec.wheels, field=field)
    changes = {k: v for k, v in spec.overrides.model_dump().items() if v is not None}
    body = dataclasses.replace(body, **changes)
    constraint = spec.constraints if isinstance(spec.constraints, str) else spec.constraints.A_s
    names: dict[str, Any] = {}
    if not isinstance(spec.constraints, str):
        names = {"s_names": spec.constraints.split.s, "r_name": spec.constraints.split.r[0]}
    try:
        body.parameters()  # the same physical checks as the built-in model
        model = UrdfWheeledModel(body, constraint, spec.actuation, field=field, **names)
        model.urdf_source = source  # its collision geometry, for avoidance
        return model
    except ConfigurationError as error:
        raise prefixed(error, field) from None


def _check_constraint_formulas(spec: UrdfWheeledSpec, field: str, q0: Any) -> None:
    """Each declared A_s(r) entry must be finite at the start r and over a turn.

    The model builder evaluates A_s where it needs to; a formula that is not
    finite there would be reported against the whole model.
    """
    if isinstance(spec.constraints, str):
        return
    from ..expressions import parse_matrix

    r_name = spec.constraints.split.r[0]
    where = f"{field}.constraints.A_s"
    matrix = parse_matrix(spec.constraints.A_s, [r_name], where)
    start = [float(q0[-1])] if q0 is not None and len(q0) == 3 else []
    for r in [*start, *np.linspace(-np.pi, np.pi, 9)]:
        with np.errstate(all="ignore"):
            for i, row in enumerate(matrix.entries):
                for j, entry in enumerate(row):
                    try:
                        value = complex(entry.evaluate({r_name: np.float64(r)}))
                    except (ArithmeticError, ValueError) as error:
                        value = complex(np.nan)
                        reason = f"{type(error).__name__}"
                    else:
                        reason = f"{value.real:g}"
                    if not np.isfinite(value):
                        raise ConfigurationError(
                            f"{where}[{i}][{j}]",
                            f"'{entry}' is not finite at {r_name} = {r:.4g} (value {reason})",
                            "give a formula that is finite for every angle",
                        )


def _check_mass_matrix(model: PinocchioModel, q0: Any, field: str) -> None:
    """M(q0) must be positive definite: every joint moves some mass or armature."""
    M = np.asarray(model.mass_matrix(np.asarray(q0, dtype=float)), dtype=float)
    if M.size == 0:
        return
    if not np.all(np.isfinite(M)):
        raise ConfigurationError(field, "the mass matrix at the initial q is not finite")
    eigenvalues = np.linalg.eigvalsh(0.5 * (M + M.T))
    scale = max(float(np.max(np.abs(np.diag(M)))), 1e-300)
    if eigenvalues[0] > 1e-12 * scale:
        return
    diagonal = np.diag(M)
    joint = int(np.argmin(diagonal))
    names = list(getattr(model, "coordinate_names", [])) or [f"q[{joint}]"]
    name = names[joint] if joint < len(names) else f"q[{joint}]"
    raise ConfigurationError(
        field,
        f"the mass matrix at the initial q is singular (smallest eigenvalue "
        f"{eigenvalues[0]:.3g}): joint '{name}' moves no mass",
        "give the links it moves a mass and an inertia, or set armature",
    )


def _declared_limits(model: ConstrainedModel, spec: Any) -> tuple[Any, Any] | None:
    """(effort [m], velocity [m]) the URDF declares for the model's inputs, or None.

    A fixed-base URDF robot: its joints' limits (after locking), in input
    order. A differential wheeled base: its wheel joints' limits, in input
    order (right, left). Zero or missing values are no limit (URDF uses 0
    for "not given"). Other models declare none.
    """
    if isinstance(model, PinocchioModel):
        effort = np.array(model.pin_model.effortLimit, dtype=float)
        velocity = np.array(model.pin_model.velocityLimit, dtype=float)
    elif isinstance(model, UrdfWheeledModel) and model.actuation == "differential":
        source = Path(str(getattr(model, "urdf_source", "")))
        # Inputs are (tau_right, tau_left): the wheels in reverse order.
        values = _joint_limits(str(source), source.stat().st_mtime_ns, tuple(reversed(spec.wheels)))
        effort, velocity = np.array(values).T
    else:
        return None
    effort = np.where(effort > 0.0, effort, np.inf)
    velocity = np.where((velocity > 0.0) & np.isfinite(effort), velocity, np.inf)
    if not np.any(np.isfinite(effort)):
        return None
    return effort, velocity


@functools.lru_cache(maxsize=64)
def _joint_limits(
    source: str, modified: int, joints: tuple[str, ...]
) -> tuple[tuple[float, float], ...]:
    """(effort, velocity) the URDF at ``source`` declares for ``joints`` (0: not given).

    Read once per file and version (``modified``), not once per robot of a team.
    """
    from lxml import etree

    tree = etree.parse(source, etree.XMLParser(remove_comments=True))
    elements = {element.get("name"): element for element in tree.iter("joint")}
    values = []
    for joint in joints:
        element = elements.get(joint)
        limit = element.find("limit") if element is not None else None
        values.append(
            tuple(
                float(limit.get(key, 0.0)) if limit is not None else 0.0
                for key in ("effort", "velocity")
            )
        )
    return tuple(values)  # type: ignore[arg-type]


def _build_limits(spec: Any, model: ConstrainedModel, field: str) -> ActuatorLimits | None:
    """The agent's actuator limits from ``model.limits`` and the URDF (schema LimitsSpec)."""
    given = spec.limits
    if given is False:
        return None
    declared = _declared_limits(model, spec)
    if given is True:
        if declared is None:
            return None
        return _scoped(lambda: ActuatorLimits(*declared, source="urdf"), field)
    m = model.m
    values = {}
    for key, default in zip(("effort", "velocity"), declared or (None, None), strict=True):
        value = getattr(given, key)
        if value is None:
            values[key] = np.full(m, np.inf) if default is None else default
            continue
        vector = np.atleast_1d(np.asarray(value, dtype=float))
        if vector.size == 1:
            vector = np.full(m, float(vector[0]))
        if vector.size != m:
            raise ConfigurationError(
                f"{field}.limits.{key}",
                f"{vector.size} values for {m} inputs",
                f"give one value, or one per input ({', '.join(model.input_names)})",
            )
        values[key] = vector
    source = "yaml" if declared is None else "yaml+urdf"
    if not np.any(np.isfinite(values["effort"])) and not np.any(np.isfinite(values["velocity"])):
        return None
    return _scoped(
        lambda: ActuatorLimits(
            values["effort"], values["velocity"], knee=given.knee, source=source
        ),
        field,
    )


def _build_agent(
    spec: AgentSpec, field: str, base_dir: Path, tolerances: TolerancesSpec | None = None
) -> Agent:
    if isinstance(spec.model, UrdfWheeledSpec):
        _check_constraint_formulas(spec.model, f"{field}.model", spec.initial.q)
    model = build_model(spec.model, f"{field}.model", base_dir)
    if isinstance(model, PinocchioModel):
        model.check_configuration(spec.initial.q, f"{field}.initial.q")
        _check_mass_matrix(model, spec.initial.q, f"{field}.model")
    if isinstance(spec.controller, RPassiveControllerSpec):
        # A team arm under the r-passivity law: built with the graph (build_team).
        if not isinstance(model, PinocchioModel):
            raise ConfigurationError(
                f"{field}.controller.type", "'r_passive' needs a model of type 'urdf' (an arm)"
            )
        return Agent(
            spec.name,
            model,
            _PendingTeamLaw(spec, field),
            np.asarray(spec.initial.q),
            np.asarray(spec.initial.nu if spec.initial.nu is not None else np.zeros(model.n)),
            _build_limits(spec.model, model, f"{field}.model"),
        )
    if isinstance(spec.controller, PcdControllerSpec) and (
        spec.controller.goal is None or spec.controller.goal.s is None
    ):
        # A wheeled team member: its law is built with the graph (build_team).
        if not isinstance(model, PcdModel):
            raise ConfigurationError(f"{field}.controller.type", "'pcd_ida_pbc' needs a PCD model")
        nu0 = spec.initial.nu if spec.initial.nu is not None else np.zeros(model.n - model.k)
        return Agent(
            spec.name,
            model,
            _PendingTeamLaw(spec, field),
            np.asarray(spec.initial.q),
            np.asarray(nu0),
            _build_limits(spec.model, model, f"{field}.model"),
        )
    try:
        controller = build_controller(
            spec.controller,
            model,
            f"{field}.controller",
            f"{field}.model",
            spec.initial.q,
            tolerances,
        )
    except NotInPcdClass as error:
        needs = f"controller type '{spec.controller.type}' needs a model in the PCD class"
        if isinstance(spec.model, DifferentialDriveSpec) and spec.model.com_lateral_offset != 0.0:
            raise renamed(
                error, f"{field}.model.com_lateral_offset", f"{needs}: set com_lateral_offset to 0"
            ) from None
        raise renamed(error, fix=f"{needs}; change the model") from None
    design = getattr(controller, "design", None)
    if design is not None and hasattr(design, "domain_problem"):
        problem = design.domain_problem(np.asarray(spec.initial.q, dtype=float))
        if problem is not None:
            raise ConfigurationError(f"{field}.initial.q", problem, "start inside the domain")
    n_nu = model.n - model.k
    nu0 = spec.initial.nu if spec.initial.nu is not None else np.zeros(n_nu)
    actuators = _build_limits(spec.model, model, f"{field}.model")
    try:
        return Agent(
            spec.name, model, controller, np.asarray(spec.initial.q), np.asarray(nu0), actuators
        )
    except ConfigurationError as error:
        problem = error.problem
        which = "q" if error.field.endswith(".q") else "nu"
        raise ConfigurationError(f"{field}.initial.{which}", problem, error.fix) from None


def build_controller(
    spec: ControllerSpec,
    model: ConstrainedModel,
    field: str = "controller",
    model_field: str = "model",
    initial_q: Any = None,
    tolerances: TolerancesSpec | None = None,
) -> Controller:
    """Controller from its spec, for ``model``.

    ``tolerances`` (default: the defaults of a scenario file) set the stall
    test of ``pcd_ida_pbc``'s re-aim remedy (:meth:`StallEscape.for_tolerances`).
    """
    if isinstance(spec, RPassiveControllerSpec):
        raise ConfigurationError(
            f"{field}.type",
            "'r_passive' is a team law: it is built with the scenario's graph",
            "name the agent in graph.edges of a scenario",
        )
    if isinstance(spec, PassiveControllerSpec):
        if model.m < model.n - model.k:
            raise ConfigurationError(
                f"{field}.type",
                "'passive' needs a fully actuated model (M_d = M, V_d = 0 is not matched here)",
                "use the model's own IDA-PBC design",
            )
        try:
            return IdaPbcController(model, ZeroPotential(model.n), "plant", damping=spec.K_v)
        except ConfigurationError as error:
            raise prefixed(error, field) from None
    if isinstance(spec, ManipulatorControllerSpec):
        return _build_manipulator_controller(spec, model, field, initial_q)
    if isinstance(spec, CartPendulumControllerSpec):
        if not isinstance(model, CartPendulumModel):
            raise ConfigurationError(
                f"{field}.type", "'cart_pendulum_ida_pbc' needs a model of type 'cart_pendulum'"
            )
        try:
            return CartPendulumController(
                model,
                goal_z=None if spec.goal is None else spec.goal.z,
                K_z=spec.K_z,
                damping=spec.K_v,
                K_d=spec.K_d,
                k=spec.k,
                m22=spec.m22,
                field=field,
            )
        except ConfigurationError as error:
            raise prefixed(error, field) from None
    if isinstance(spec, PvtolControllerSpec):
        if not isinstance(model, PvtolModel):
            raise ConfigurationError(
                f"{field}.type", "'pvtol_ida_pbc' needs a model of type 'pvtol'"
            )
        try:
            return PvtolController(
                model,
                goal_z=None if spec.goal is None else spec.goal.z,
                K_z=spec.K_z,
                K_d=spec.K_d,
                k1=spec.k1,
                k2=spec.k2,
                k3=spec.k3,
                damping=spec.K_v,
                field=field,
            )
        except ConfigurationError as error:
            raise prefixed(error, field) from None
    if not isinstance(model, PcdModel):
        raise ConfigurationError(f"{field}.type", f"'{spec.type}' needs a model in the PCD class")
    if spec.K_v is not None and spec.reduced_damping is not None:
        raise ConfigurationError(
            f"{field}.K_v",
            "K_v and reduced_damping are both given",
            "keep one of them: K_v in input space or reduced_damping on the reduced velocities",
        )
    if spec.K_v is None and spec.reduced_damping is None:
        raise ConfigurationError(
            f"{field}.K_v",
            "no damping given",
            "add K_v (input space) or reduced_damping (reduced velocities)",
        )
    try:
        if isinstance(spec, PcdControllerSpec):
            # Team members without goal.s are built by build_team.
            assert spec.goal is not None and spec.goal.s is not None
            escape = spec.stall_escape
            tol = tolerances if tolerances is not None else TolerancesSpec()
            settings = {} if escape is True or escape is False else escape.model_dump()
            return PcdController(
                model,
                goal_s=spec.goal.s,
                goal_r=spec.goal.r,
                Q_s=spec.Q_s,
                Q_r=spec.Q_r,
                Q_r_goal=spec.Q_r_goal,
                M_ds=spec.M_ds,
                M_dr=spec.M_dr,
                damping=spec.K_v,
                reduced_damping=spec.reduced_damping,
                J_s=spec.J_s,
                J_r=spec.J_r,
                goal_force_limit=spec.goal_force_limit,
                switch=_scoped(lambda: BranchSwitch(**spec.switch.model_dump()), f"{field}"),
                stall_escape=(
                    None
                    if escape is False
                    else _scoped(
                        lambda: StallEscape.for_tolerances(
                            tol.position, tol.rest_speed, **settings
                        ),
                        f"{field}",
                    )
                ),
                field=field,
                model_field=model_field,
            )
        return PbscController(
            model,
            goal_s=spec.goal.s,
            K_s=spec.K_s,
            K_r=spec.K_r,
            r_sequence=spec.r_sequence,
            damping=spec.K_v,
            reduced_damping=spec.reduced_damping,
            switching=_scoped(lambda: PbscSwitching(**spec.switching.model_dump()), f"{field}"),
            field=field,
            model_field=model_field,
        )
    except ConfigurationError as error:
        raise prefixed(error, field) from None


def _build_manipulator_controller(
    spec: ManipulatorControllerSpec, model: ConstrainedModel, field: str, initial_q: Any
) -> Controller:
    if not isinstance(model, PinocchioModel):
        raise ConfigurationError(
            f"{field}.type", "'ida_pbc' needs a model of type 'urdf' (a fully actuated robot)"
        )
    goal = spec.goal
    posture = spec.posture if spec.posture is not None else initial_q
    try:
        return ManipulatorController(
            model,
            K_p=spec.K_p,
            damping=spec.K_v,
            goal_q=goal.q,
            goal_position=goal.position,
            frame=goal.frame,
            posture=posture if spec.posture_weight is not None else None,
            posture_weight=spec.posture_weight,
            desired_inertia=spec.desired_inertia,
            field=field,
        )
    except ConfigurationError as error:
        if error.field == "M_d":  # the library's name of the YAML key desired_inertia
            error = renamed(error, "desired_inertia")
        raise prefixed(error, field) from None


def _scoped(factory: Any, prefix: str) -> Any:
    try:
        return factory()
    except ConfigurationError as error:
        raise prefixed(error, prefix) from None
