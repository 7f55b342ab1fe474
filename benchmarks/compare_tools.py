"""Side-by-side with the tools users would pick instead (issue 7, item 4).

The same closed loop, the paper's single-robot scenario
(``scenarios/paper_single_robot.yaml``, the proposed IDA-PBC + PCD law only),
simulated over the same horizon with the same tolerances by

- nhpbc: ``simulate([agent], options)`` (solve_ivp, guards as terminal events);
- python-control (``control.nlsys`` + ``input_output_response``), three ways:
  ``interconnect_numpy`` (a plant ``nlsys`` and a static controller ``nlsys``
  joined by ``interconnect``: the idiomatic block diagram),
  ``closed_loop_numpy`` (one closed-loop ``nlsys`` with the hand-written law),
  ``closed_loop_nhpbc`` (one closed-loop ``nlsys`` whose update function calls
  nhpbc's ``reduce`` / ``compute_input`` / ``dynamics``: "python-control
  driving nhpbc's law");
- Drake: a ``LeafSystem`` plant (continuous state) and a ``LeafSystem``
  controller (the branch as discrete state, the switch as a witness function)
  wired in a ``DiagramBuilder`` and run by ``Simulator`` with RK3 and RK5.

The hand-written plant and law are written from docs/theory.md (THEORY §1, §2,
§4, §6), not taken from nhpbc: for the differential drive M̃ = diag(m, I₀) is
constant, so ∂H̃/∂q = 0 and the reduced plant is q̇ = (v cos θ, v sin θ, ω),
ṗ̃ = Y ν + F̃ τ with Y = m d ω [[0, 1], [-1, 0]]; the law (M_d = M̃, J = 0) is
τ = F̃⁻¹ (−Sᵀ ∂V_d/∂q − Y ν − B ν).

The branch switch. With θ free (the paper scenario) the law never leaves
branch 1: its guards are constant, no tool has an event to handle. A second
case, ``heading_goal`` (r* = 0, Q_r_goal = 2), does switch (at ≈ 4.75 s), and
every tool handles it: nhpbc by a terminal event; python-control, which has
no events, piecewise (simulate, evaluate the guard on the returned samples,
locate the crossing between the two samples that bracket it with brentq on
short re-simulations from the earlier sample, restart in the new branch);
Drake by a witness function with an unrestricted update of the branch.

Timing is one user-level run (build the systems, simulate, get the samples
on the 100 Hz log grid), best of 3; nhpbc's time also includes its logs
(τ, H_d, V_d, constraint residual per sample), which the others do not make.

Run: ``python benchmarks/compare_tools.py`` (writes
benchmarks/results/compare_tools.json; about 30 s).
"""

from __future__ import annotations

import cProfile
import io
import json
import os
import platform
import pstats
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import scipy
import yaml
from scipy.optimize import brentq

import nhpbc
from nhpbc.io.scenario import scenario_from_dict
from nhpbc.simulation import Agent, SimulationOptions, simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_single_robot.yaml"
RESULTS = ROOT / "benchmarks" / "results" / "compare_tools.json"

#: The issue's target: nhpbc at least this many times faster than each tool.
TARGET_RATIO = 10.0

Array = np.ndarray


# -- the case: everything a tool needs, read once from the nhpbc scenario ----------


@dataclass(frozen=True)
class Case:
    """One differential-drive closed loop, as plain numbers.

    State ``x = (x, y, θ, p_v, p_ω)``: q and the reduced momenta p̃ (nhpbc's
    packing, so final states compare entry by entry).
    """

    name: str
    agent: Agent  #: the nhpbc agent (reference, and the nhpbc-law variants)
    options: SimulationOptions
    mass: float
    inertia: float
    com_offset: float
    wheel_radius: float
    half_track: float
    goal_s: Array
    Q_s: Array  # (2, 2)
    Q_r: float
    B: Array  # (2, 2) reduced damping
    goal_r: float | None
    Q_r_goal: float | None
    position_threshold: float
    velocity_threshold: float
    x0: Array  # (5,)

    @property
    def grid(self) -> Array:
        """The log grid 0, 1/log_rate, ..., duration (nhpbc's)."""
        count = int(round(self.options.duration * self.options.log_rate)) + 1
        return np.linspace(0.0, self.options.duration, count)


def load_case(
    name: str = "paper",
    duration: float | None = None,
    goal_r: float | None = None,
    Q_r_goal: float = 2.0,
    switch: dict[str, float] | None = None,
) -> Case:
    """The proposed agent of the paper scenario, optionally with a heading goal.

    Args:
        name: label of the case.
        duration: horizon [s]; default the scenario's (20 s).
        goal_r: r* [rad] to make the law switch to branch 2; None keeps θ free.
        Q_r_goal: branch-2 weight (with ``goal_r``).
        switch: branch-switch thresholds (position_threshold, velocity_threshold).
    """
    data = yaml.safe_load(SCENARIO.read_text())
    data["agents"] = [agent for agent in data["agents"] if agent["name"] == "proposed"]
    controller_spec = data["agents"][0]["controller"]
    if goal_r is not None:
        controller_spec["goal"]["r"] = [goal_r]
        controller_spec["Q_r_goal"] = Q_r_goal
    if switch is not None:
        controller_spec["switch"] = dict(switch)
    if duration is not None:
        data["duration"] = duration
    scenario = scenario_from_dict(data, SCENARIO.parent)
    agent = scenario.agents[0]
    # The concrete PcdController and DifferentialDriveParameters (typed loosely here).
    controller: Any = agent.controller
    par: Any = agent.model.parameters  # type: ignore[attr-defined]
    if par.com_lateral_offset != 0.0:
        raise ValueError("the hand-written plant assumes e = 0")
    state0 = agent.model.reduce(agent.q0, agent.model.reduced_momentum(agent.q0, agent.nu0))
    # The hand-written law assumes M_d = M̃ and J = 0 (the scenario's defaults).
    if not (np.allclose(controller.M_d, state0.M_t) and not np.any(controller.J)):
        raise ValueError("the hand-written law assumes M_d = M̃ and J = 0")
    Q_s = np.array(controller.Q_s, dtype=np.float64)
    return Case(
        name=name,
        agent=agent,
        options=scenario.options,
        mass=par.mass,
        inertia=par.inertia,
        com_offset=par.com_offset,
        wheel_radius=par.wheel_radius,
        half_track=par.half_track,
        goal_s=np.asarray(controller.goal_s, dtype=float),
        Q_s=Q_s,
        Q_r=float(np.asarray(controller.Q_r).reshape(-1)[0]),
        B=np.asarray(controller.reduced_damping(state0), dtype=float),
        goal_r=None if controller.goal_r is None else float(controller.goal_r[0]),
        Q_r_goal=None
        if controller.Q_r_goal is None
        else float(np.asarray(controller.Q_r_goal).reshape(-1)[0]),
        position_threshold=controller.switch.position_threshold,
        velocity_threshold=controller.switch.velocity_threshold,
        x0=np.concatenate([state0.q, state0.p_t]),
    )


# -- the hand-written equations (THEORY §1, §2, §4, §6) ----------------------------


class Equations:
    """Plant, law and guard of the differential drive in plain numpy."""

    def __init__(self, case: Case) -> None:
        self.m, self.I0, self.md = case.mass, case.inertia, case.mass * case.com_offset
        R, b = case.wheel_radius, case.half_track
        F_t = np.array([[1.0, 1.0], [b, -b]]) / R  # F̃ = Sᵀ F
        self.F_t = F_t
        self.F_t_inv = np.linalg.inv(F_t)
        self.goal_s, self.Q_s, self.Q_r, self.B = case.goal_s, case.Q_s, case.Q_r, case.B
        self.goal_r, self.Q_r_goal = case.goal_r, case.Q_r_goal
        self.s_d, self.sdot_d = case.position_threshold, case.velocity_threshold

    def plant(self, x: Array, tau: Array) -> Array:
        """ẋ of the reduced plant: q̇ = S M̃⁻¹ p̃, ṗ̃ = Y ν + F̃ τ (∂H̃/∂q = 0 here)."""
        c, s = np.cos(x[2]), np.sin(x[2])
        v, w = x[3] / self.m, x[4] / self.I0
        f = self.F_t @ tau
        return np.array([v * c, v * s, w, self.md * w * w + f[0], -self.md * w * v + f[1]])

    def law(self, x: Array, branch: int) -> Array:
        """τ = F̃⁻¹ (−Sᵀ ∂V_d/∂q − Y ν − B ν) (M_d = M̃, J = 0)."""
        c, s = np.cos(x[2]), np.sin(x[2])
        v, w = x[3] / self.m, x[4] / self.I0
        g = self.Q_s @ (x[:2] - self.goal_s)  # ∂V_ds/∂s
        D_s = np.array([c, s])
        if branch == 1:
            # V_dr = ½ Q_r v_ω², v_ω = A_sᵀ g: ∂V_dr/∂s = Q_r v_ω Q_s A_s,
            # ∂V_dr/∂θ = Q_r v_ω (∂A_s/∂θ)ᵀ g = Q_r v_ω D_sᵀ g.
            A_s = np.array([s, -c])
            v_omega = A_s @ g
            dV_ds = g + self.Q_r * v_omega * (self.Q_s @ A_s)
            dV_dtheta = self.Q_r * v_omega * (D_s @ g)
        else:  # V_dr = ½ Q_r* (θ − θ*)²
            dV_ds = g
            dV_dtheta = self.Q_r_goal * (x[2] - self.goal_r)
        nu = np.array([v, w])
        Y_nu = np.array([self.md * w * w, -self.md * w * v])
        force = -np.array([D_s @ dV_ds, dV_dtheta]) - Y_nu - self.B @ nu
        return self.F_t_inv @ force

    def closed_loop(self, x: Array, branch: int) -> Array:
        """ẋ of the closed loop in ``branch``."""
        return self.plant(x, self.law(x, branch))

    def guards(self, x: Array, branch: int) -> Array:
        """Guard of branch 1 → 2: min(s^d − ‖s − s*‖, ṡ^d − ‖ṡ‖) (> 0 switches)."""
        if branch != 1 or self.goal_r is None:
            return np.array([-1.0])
        distance = float(np.hypot(*(x[:2] - self.goal_s)))
        speed = abs(x[3] / self.m)  # ‖ṡ‖ = |v| ‖D_s‖ = |v|
        return np.array([min(self.s_d - distance, self.sdot_d - speed)])


class Run(NamedTuple):
    """Outcome of one simulation."""

    t_final: float
    x_final: Array
    switch_times: list[float]
    samples: int
    rhs_evaluations: int | None = None


# -- nhpbc ----------------------------------------------------------------------------


def run_nhpbc(case: Case) -> Run:
    """The reference: ``simulate([agent], options)``."""
    result = simulate([case.agent], case.options)
    log = result.agents[case.agent.name]
    x = np.concatenate([log.q[-1], log.p_t[-1]])
    return Run(
        float(result.t[-1]),
        x,
        [event.time for event in result.events],
        len(result.t),
        result.rhs_evaluations,
    )


# -- python-control -----------------------------------------------------------------

_STATES = ["x", "y", "theta", "p_v", "p_w"]


def _piecewise(
    segment: Callable[[Array, Array, Any], tuple[Array, Array]],
    guards: Callable[[Array, Any], Array],
    transition: Callable[[float, Array, Any, int], Any],
    grid: Array,
    x0: Array,
    mode: Any,
) -> tuple[float, Array, list[float], int]:
    """Hybrid simulation with a simulator that has no events.

    ``segment(times, x_start, mode)`` integrates from ``times[0]`` and returns
    the samples at ``times``. Guards are checked on the samples; a crossing
    between two samples is located by brentq on re-simulations from the
    earlier one (to the integrator's accuracy), and the run restarts there in
    the new mode. A guard that turns positive and back between two samples
    is missed (solve_ivp's events share this limit at step scale).
    """
    t, x = float(grid[0]), np.asarray(x0, dtype=float)
    switches: list[float] = []
    samples = 0
    while True:
        for _ in range(8):  # settle: transitions already enabled at (t, x)
            values = guards(x, mode)
            if not np.any(values > 0.0):
                break
            mode = transition(t, x, mode, int(np.argmax(values)))
        times = np.concatenate([[t], grid[grid > t + 1e-12]])
        if times.size < 2:
            return t, x, switches, samples
        ts, xs = segment(times, x, mode)
        values = np.array([guards(xs[:, k], mode) for k in range(ts.size)])
        fired = np.flatnonzero(np.any(values[1:] > 0.0, axis=1))
        if fired.size == 0:
            samples += ts.size
            return float(ts[-1]), xs[:, -1], switches, samples
        k = int(fired[0]) + 1
        samples += k
        j = int(np.argmax(values[k]))
        t_a, x_a = float(ts[k - 1]), xs[:, k - 1]

        def guard_at(
            tau: float, t_a: float = t_a, x_a: Array = x_a, j: int = j, mode: Any = mode
        ) -> float:
            if tau <= t_a:
                return float(guards(x_a, mode)[j])
            return float(guards(segment(np.array([t_a, tau]), x_a, mode)[1][:, -1], mode)[j])

        t_switch = brentq(guard_at, t_a, float(ts[k]), xtol=1e-13, rtol=4 * np.finfo(float).eps)
        x = segment(np.array([t_a, t_switch]), x_a, mode)[1][:, -1]
        t = float(t_switch)
        mode = transition(t, x, mode, j)
        switches.append(t)


def run_control(case: Case, variant: str) -> Run:
    """python-control: ``variant`` is interconnect_numpy, closed_loop_numpy or closed_loop_nhpbc."""
    import control as ct

    options = case.options
    kwargs = {
        "solve_ivp_method": options.method,
        "solve_ivp_kwargs": {"rtol": options.rtol, "atol": options.atol},
    }
    if variant == "closed_loop_nhpbc":
        model, controller = case.agent.model, case.agent.controller

        def update(t: float, x: Array, u: Array, params: dict) -> Array:
            state = model.reduce(x[:3], x[3:])
            qdot, p_t_dot = model.dynamics(state, controller.compute_input(state, params["mode"]))
            return np.concatenate([qdot, p_t_dot])

        system = ct.nlsys(update, None, inputs=0, states=_STATES, outputs=_STATES, name="loop")

        def guards(x: Array, mode: Any) -> Array:  # type: ignore[misc]
            return controller.compute_guards(0.0, model.reduce(x[:3], x[3:]), mode)

        def transition(t: float, x: Array, mode: Any, j: int) -> Any:
            return controller.transition(t, model.reduce(x[:3], x[3:]), mode, j)

        mode0 = controller.initial_mode(0.0, model.reduce(case.x0[:3], case.x0[3:]))
    else:
        eq = Equations(case)
        if variant == "closed_loop_numpy":
            system = ct.nlsys(
                lambda t, x, u, params: eq.closed_loop(x, params["mode"]),
                None,
                inputs=0,
                states=_STATES,
                outputs=_STATES,
                name="loop",
                params={"mode": 1},
            )
        elif variant == "interconnect_numpy":
            plant = ct.nlsys(
                lambda t, x, u, params: eq.plant(x, u),
                None,
                inputs=["tau_R", "tau_L"],
                states=_STATES,
                outputs=_STATES,
                name="plant",
            )
            law = ct.nlsys(
                None,
                lambda t, x, u, params: eq.law(u, params["mode"]),
                inputs=_STATES,
                outputs=["tau_R", "tau_L"],
                name="law",
                params={"mode": 1},
            )
            # Signals connect by name; the closed loop has no external input.
            system = ct.interconnect([plant, law], inplist=[], outlist=_STATES, name="loop")
        else:
            raise ValueError(f"unknown python-control variant '{variant}'")
        guards = eq.guards  # type: ignore[assignment]

        def transition(t: float, x: Array, mode: Any, j: int) -> Any:
            return 2

        mode0 = 1

    def segment(times: Array, x_start: Array, mode: Any) -> tuple[Array, Array]:
        response = ct.input_output_response(
            system, times, 0.0, x_start, params={"mode": mode}, return_states=True, **kwargs
        )
        # Plain arrays: indexing python-control's NamedSignal costs a few µs each time.
        return np.asarray(response.time), np.asarray(response.states)

    t_final, x_final, switches, samples = _piecewise(
        segment, guards, transition, case.grid, case.x0, mode0
    )
    return Run(t_final, x_final, switches, samples)


# -- Drake ----------------------------------------------------------------------------


def run_drake(case: Case, integrator: str = "runge_kutta3", accuracy: float | None = None) -> Run:
    """Drake: LeafSystem plant + LeafSystem controller in a Diagram, run by Simulator.

    Args:
        case: the closed loop.
        integrator: a name accepted by ``ResetIntegratorFromFlags``.
        accuracy: the integrator's target accuracy; default the case's rtol.
    """
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
    from pydrake.systems.framework import (
        BasicVector,
        DiagramBuilder,
        LeafSystem,
        UnrestrictedUpdateEvent,
        WitnessFunctionDirection,
    )
    from pydrake.systems.primitives import LogVectorOutput

    eq = Equations(case)
    switches: list[float] = []

    class Plant(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self.DeclareVectorInputPort("tau", 2)
            state_index = self.DeclareContinuousState(5)
            # A state output port does not depend on the input: no algebraic loop.
            self.DeclareStateOutputPort("x", state_index)

        def DoCalcTimeDerivatives(self, context, derivatives) -> None:  # noqa: N802
            x = context.get_continuous_state_vector().CopyToVector()
            tau = np.asarray(self.get_input_port(0).Eval(context))
            derivatives.get_mutable_vector().SetFromVector(eq.plant(x, tau))

    class Law(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self.DeclareVectorInputPort("x", 5)
            self._branch = self.DeclareDiscreteState(BasicVector(np.array([1.0])))  # type: ignore[arg-type]
            self.DeclareVectorOutputPort("tau", 2, self._calc_tau)
            self._witness = self.MakeWitnessFunction(
                "branch_switch",
                WitnessFunctionDirection.kNegativeThenNonNegative,
                self._guard,
                UnrestrictedUpdateEvent(self._switch),
            )

        def _branch_of(self, context) -> int:
            return int(context.get_discrete_state(self._branch).GetAtIndex(0))

        def _calc_tau(self, context, output) -> None:
            x = np.asarray(self.get_input_port(0).Eval(context))
            output.SetFromVector(eq.law(x, self._branch_of(context)))

        def _guard(self, context) -> float:
            return float(eq.guards(np.asarray(self.get_input_port(0).Eval(context)), 1)[0])

        def _switch(self, context, event, state) -> None:
            switches.append(context.get_time())
            state.get_mutable_discrete_state(self._branch).SetAtIndex(0, 2.0)

        def DoGetWitnessFunctions(self, context):  # noqa: N802
            if eq.goal_r is None or self._branch_of(context) != 1:
                return []
            return [self._witness]

    builder = DiagramBuilder()
    plant = builder.AddSystem(Plant())
    law = builder.AddSystem(Law())
    builder.Connect(plant.get_output_port(0), law.get_input_port(0))
    builder.Connect(law.get_output_port(0), plant.get_input_port(0))
    logger = LogVectorOutput(plant.get_output_port(0), builder, 1.0 / case.options.log_rate)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetContinuousState(np.asarray(case.x0, dtype=np.float64))  # type: ignore[arg-type]
    ResetIntegratorFromFlags(simulator, integrator, 1.0)
    accuracy = case.options.rtol if accuracy is None else accuracy
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    # The witness isolation reads the accuracy from the context.
    context.SetAccuracy(accuracy)
    simulator.Initialize()
    simulator.AdvanceTo(case.options.duration)
    x = context.get_continuous_state_vector().CopyToVector()
    samples = logger.FindLog(context).sample_times().size
    return Run(context.get_time(), x, switches, samples, None)  # type: ignore[arg-type]


# -- measuring ------------------------------------------------------------------------


def best_of(function: Callable[[], Run], repeats: int = 3) -> tuple[float, Run]:
    """Best wall time of ``repeats`` runs [s], and the last run."""
    best, run = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        run = function()
        best = min(best, time.perf_counter() - start)
    assert run is not None
    return best, run


#: Functions whose cumulative time splits each tool's run (file suffix, name).
BREAKDOWN = {
    "nhpbc": {
        "integration (run_continuous)": ("simulation/continuous.py", "run_continuous"),
        "logs (record_continuous: tau, H_d, V_d, residuals per sample)": (
            "simulation/logs.py",
            "record_continuous",
        ),
        "model.reduce": ("models/model.py", "reduce"),
        "controller.compute_input": ("controllers/ida_pbc.py", "compute_input"),
    },
    "python-control": {
        "solve_ivp": ("scipy/integrate/_ivp/ivp.py", "solve_ivp"),
        "input_output_response": ("control/nlsys.py", "input_output_response"),
        "interconnect static io": ("control/nlsys.py", "_compute_static_io"),
        "input interpolation (ufun)": ("control/nlsys.py", "ufun"),
        "hand-written law": ("benchmarks/compare_tools.py", "law"),
        "hand-written plant": ("benchmarks/compare_tools.py", "plant"),
        "nhpbc model.reduce": ("models/model.py", "reduce"),
        "nhpbc compute_input": ("controllers/ida_pbc.py", "compute_input"),
        "guards on samples": ("benchmarks/compare_tools.py", "guards"),
    },
    "drake": {
        "Simulator.AdvanceTo": ("~", "<built-in method pydrake.systems.analysis.AdvanceTo>"),
        "hand-written law": ("benchmarks/compare_tools.py", "law"),
        "hand-written plant": ("benchmarks/compare_tools.py", "plant"),
        "port Eval": ("~", "<built-in method pydrake.systems.framework.Eval>"),
    },
}


def profile(
    function: Callable[[], Any], watch: dict[str, tuple[str, str]], top: int = 8
) -> dict[str, Any]:
    """cProfile of one run: top entries by own time, and the cumulative time of ``watch``."""
    profiler = cProfile.Profile()
    profiler.enable()
    start = time.perf_counter()
    function()
    elapsed = time.perf_counter() - start
    profiler.disable()
    stats = pstats.Stats(profiler, stream=io.StringIO()).stats  # type: ignore[attr-defined]
    rows = []
    for (filename, line, name), (_, ncalls, tottime, cumtime, _) in sorted(
        stats.items(), key=lambda item: item[1][2], reverse=True
    )[:top]:
        where = filename.split("site-packages/")[-1].replace(str(ROOT) + "/", "")
        rows.append(
            {
                "function": f"{where}:{line}({name})",
                "ncalls": ncalls,
                "tottime_s": round(tottime, 4),
                "cumtime_s": round(cumtime, 4),
            }
        )
    breakdown = {}
    for label, (suffix, func) in watch.items():
        hits = [
            (value[1], value[3])
            for (filename, _, name), value in stats.items()
            if name == func and filename.endswith(suffix)
        ]
        if hits:
            breakdown[label] = {
                "ncalls": sum(h[0] for h in hits),
                "cumtime_s": round(sum(h[1] for h in hits), 4),
                "share": round(sum(h[1] for h in hits) / elapsed, 3),
            }
    return {"profiled_wall_s": round(elapsed, 4), "breakdown": breakdown, "top_tottime": rows}


def _machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "nhpbc": nhpbc.__version__ if hasattr(nhpbc, "__version__") else "0.1.0",
        "note": "shared 2-core machine; runs made one at a time",
    }


def _tools() -> list[dict[str, Any]]:
    """The contenders: name, runner factory, version (None if not installed)."""
    tools: list[dict[str, Any]] = []
    try:
        import control

        control_version: str | None = control.__version__
        control_error = None
    except ImportError as error:
        control_version, control_error = None, str(error)
    for variant in ("interconnect_numpy", "closed_loop_numpy", "closed_loop_nhpbc"):
        tools.append(
            {
                "name": f"python-control/{variant}",
                "make": lambda case, v=variant: lambda: run_control(case, v),
                "version": control_version,
                "error": control_error,
            }
        )
    try:
        import pydrake

        drake_version: str | None = getattr(pydrake, "__version__", None)
        if drake_version is None:
            from importlib.metadata import version

            drake_version = version("drake")
        drake_error = None
    except ImportError as error:
        drake_version, drake_error = None, f"pip install drake failed or missing: {error}"
    for integrator in ("runge_kutta3", "runge_kutta5"):
        tools.append(
            {
                "name": f"drake/{integrator}",
                "make": lambda case, i=integrator: lambda: run_drake(case, i),
                "version": drake_version,
                "error": drake_error,
            }
        )
    return tools


def import_time(module: str) -> float | None:
    """Wall time of ``import module`` in a fresh interpreter [s] (a one-off cost)."""
    import subprocess
    import sys

    code = f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return float(done.stdout) if done.returncode == 0 else None


def _installed() -> list[tuple[str, str, str | None, str | None]]:
    """(tool, pip package, version or None, import error or None)."""
    from importlib.metadata import PackageNotFoundError, version

    rows: list[tuple[str, str, str | None, str | None]] = []
    for tool, package in (("python-control", "control"), ("drake", "drake")):
        try:
            rows.append((tool, package, version(package), None))
        except PackageNotFoundError as error:
            rows.append((tool, package, None, str(error)))
    return rows


def _difference(x: Array, reference: Array) -> dict[str, Any]:
    delta = np.asarray(x) - np.asarray(reference)
    return {
        "max_abs": float(np.max(np.abs(delta))),
        "position": float(np.hypot(delta[0], delta[1])),
        "theta": float(abs(delta[2])),
        "momenta": float(np.max(np.abs(delta[3:]))),
    }


def compare(case: Case, repeats: int = 3, with_profiles: bool = True) -> dict[str, Any]:
    """Time and check every tool on ``case`` against nhpbc."""
    duration = case.options.duration
    wall, reference = best_of(lambda: run_nhpbc(case), repeats)
    out: dict[str, Any] = {
        "horizon_s": duration,
        "integrator": {
            "method": case.options.method,
            "rtol": case.options.rtol,
            "atol": case.options.atol,
        },
        "nhpbc": {
            "wall_time_s": wall,
            "realtime_factor": duration / wall,
            "final_state": reference.x_final.tolist(),
            "switch_times": reference.switch_times,
            "rhs_evaluations": reference.rhs_evaluations,
            "samples": reference.samples,
        },
        "tools": {},
    }
    if with_profiles:
        out["nhpbc"]["profile"] = profile(lambda: run_nhpbc(case), BREAKDOWN["nhpbc"])
    for tool in _tools():
        name = tool["name"]
        if tool["version"] is None:
            out["tools"][name] = {"installed": False, "error": tool["error"]}
            continue
        runner = tool["make"](case)
        tool_wall, run = best_of(runner, repeats)
        entry = {
            "installed": True,
            "version": tool["version"],
            "wall_time_s": tool_wall,
            "realtime_factor": duration / tool_wall,
            "final_time_s": run.t_final,
            "final_state": run.x_final.tolist(),
            "difference_to_nhpbc": _difference(run.x_final, reference.x_final),
            "switch_times": run.switch_times,
            "samples": run.samples,
            "speed_ratio_nhpbc_over_tool": tool_wall / wall,
            "target_met": tool_wall / wall >= TARGET_RATIO,
        }
        if with_profiles:
            entry["profile"] = profile(runner, BREAKDOWN[name.split("/")[0]])
        out["tools"][name] = entry
        print(
            f"  {case.name:12s} {name:34s} {tool_wall:8.3f} s  x{tool_wall / wall:6.2f}  "
            f"Δ {entry['difference_to_nhpbc']['max_abs']:.2e}",
            flush=True,
        )
    return out


def main() -> dict[str, Any]:
    """Run both cases and write benchmarks/results/compare_tools.json."""
    cases = [
        load_case("paper"),
        load_case("heading_goal", goal_r=0.0),
    ]
    results: dict[str, Any] = {
        "description": (
            "nhpbc vs python-control and Drake on the paper single-robot scenario "
            "(proposed law only); wall time = best of 3 user-level runs"
        ),
        "target": f"nhpbc >= {TARGET_RATIO:g}x faster than each tool",
        "machine": _machine(),
        "import_time_s": {
            module: import_time(module) for module in ("nhpbc.simulation", "control", "pydrake.all")
        },
        "cases": {},
    }
    for case in cases:
        print(f"case {case.name}", flush=True)
        results["cases"][case.name] = compare(case)
        nh = results["cases"][case.name]["nhpbc"]
        print(f"  {case.name:12s} {'nhpbc':34s} {nh['wall_time_s']:8.3f} s", flush=True)
    results["installation"] = {
        name: (
            f"pip install {package}: {tool_version} from PyPI"
            if tool_version
            else f"not installed ({error})"
        )
        for name, package, tool_version, error in _installed()
    }
    results["verdict"] = {
        case_name: {
            tool: (
                f"nhpbc {entry['speed_ratio_nhpbc_over_tool']:.2f}x the speed of this tool: "
                + ("target met" if entry["target_met"] else "target NOT met")
            )
            if entry.get("installed")
            else "skipped: not installed"
            for tool, entry in case_results["tools"].items()
        }
        for case_name, case_results in results["cases"].items()
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    return results


__all__ = [
    "Case",
    "Equations",
    "compare",
    "load_case",
    "main",
    "run_control",
    "run_drake",
    "run_nhpbc",
]

if __name__ == "__main__":
    main()
