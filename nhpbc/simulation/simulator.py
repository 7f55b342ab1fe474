"""Closed-loop simulation of agents: continuous (events) or sampled (ZOH).

Continuous mode integrates the closed loop with :func:`scipy.integrate.solve_ivp`;
controller guards are located as terminal events and the integrator restarts
in the new mode, so no step straddles a switch.

Sampled mode is what a digital controller does: at each sample (rate
``control_rate``) the guards are checked, τ is computed and held (zero-order
hold), and the plant is integrated across the sample period by classical
Runge–Kutta with ``substeps`` steps.

Both are deterministic: the same input gives the same output, bit for bit,
on one machine.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

from ..checks import as_vector, check_positive
from ..controllers.controller import Controller
from ..exceptions import ConfigurationError
from ..models.model import ConstrainedModel
from .result import AgentLog, AvoidanceLog, SimulationResult, SwitchEvent, TeamLog

Array = npt.NDArray[np.float64]
ProgressCallback = Callable[[float], None]

#: Largest number of mode changes accepted at one instant (guards that keep
#: firing after a transition are a controller bug, not a result).
_MAX_INSTANT_TRANSITIONS = 8


@dataclass
class Agent:
    """One robot: its model, its controller and its initial state.

    Attributes:
        name: unique name.
        model: the plant.
        controller: the law (``controller.model`` should be ``model``).
        q0: initial configuration [n].
        nu0: initial reduced velocities ν [n - k].
    """

    name: str
    model: ConstrainedModel
    controller: Controller
    q0: Array
    nu0: Array

    def __post_init__(self) -> None:
        self.q0 = as_vector(self.q0, self.model.n, f"{self.name}.initial.q")
        self.nu0 = as_vector(self.nu0, self.model.n - self.model.k, f"{self.name}.initial.nu")


@dataclass(frozen=True)
class SimulationOptions:
    """How to simulate.

    Attributes:
        duration: simulated time [s].
        control_rate: None for the continuous closed loop, else the sample
            rate of the ZOH controller [Hz].
        log_rate: rate of the logged samples [Hz].
        rtol: relative tolerance of the continuous integrator.
        atol: absolute tolerance of the continuous integrator.
        method: solve_ivp method of the continuous integrator.
        substeps: RK4 steps per sample period in sampled mode.
        max_position: a coordinate beyond this magnitude counts as diverged.
        max_velocity: a reduced velocity beyond this magnitude counts as
            diverged (it also keeps a blowing-up run from grinding the
            integrator to ever smaller steps) [m/s or rad/s].
    """

    duration: float
    control_rate: float | None = None
    log_rate: float = 100.0
    rtol: float = 1e-9
    atol: float = 1e-11
    method: str = "DOP853"
    substeps: int = 1
    max_position: float = 1e6
    max_velocity: float = 1e3

    def __post_init__(self) -> None:
        check_positive(self.duration, "duration")
        check_positive(self.log_rate, "log_rate")
        if self.control_rate is not None:
            check_positive(self.control_rate, "control_rate")
        if self.substeps < 1:
            raise ConfigurationError("substeps", "must be at least 1")
        if self.method not in ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"):
            raise ConfigurationError(
                "integrator.method",
                f"unknown method '{self.method}'",
                "use RK45, RK23, DOP853, Radau, BDF or LSODA",
            )


class _Diverged(Exception):
    def __init__(self, t: float, message: str) -> None:
        super().__init__(message)
        self.t = t


class _Team:
    """Packs the agents' states into one vector and evaluates the closed loop."""

    def __init__(
        self, agents: Sequence[Agent], options: SimulationOptions, avoidance: Any = None
    ) -> None:
        self.agents = list(agents)
        self.avoidance = avoidance
        # Closest approach per pair seen at true trajectory points: (distance, t).
        self.pair_minimum: dict[tuple[int, int], tuple[float, float]] = {}
        self._sensed_key: bytes | None = None
        self.max_position = options.max_position
        self.max_velocity = options.max_velocity
        self.slices: list[tuple[slice, slice]] = []
        offset = 0
        for agent in self.agents:
            n, r = agent.model.n, agent.model.n - agent.model.k
            self.slices.append((slice(offset, offset + n), slice(offset + n, offset + n + r)))
            offset += n + r
        self.size = offset
        self.modes: list[Any] = [None] * len(self.agents)
        self.evaluations = 0
        # Agents in a team (their controllers read neighbours' z).
        self.cooperative = {
            i
            for i, agent in enumerate(self.agents)
            if getattr(agent.controller, "cooperative", False)
        }
        names = {agent.name for agent in self.agents}
        self.index = {agent.name: i for i, agent in enumerate(self.agents)}
        for i in self.cooperative:
            missing = set(self.agents[i].controller.neighbours) - names  # type: ignore[attr-defined]
            if missing:
                raise ConfigurationError(
                    "graph",
                    f"{self.agents[i].name}'s neighbours {sorted(missing)} are not in the run",
                )

    def initial_state(self) -> Array:
        x = np.zeros(self.size)
        for agent, (sq, sp) in zip(self.agents, self.slices, strict=True):
            x[sq] = agent.q0
            x[sp] = agent.model.reduced_momentum(agent.q0, agent.nu0)
        return x

    def reduce(self, i: int, x: Array) -> Any:
        sq, sp = self.slices[i]
        return self.agents[i].model.reduce(x[sq], x[sp])

    def check(self, t: float, i: int, state: Any) -> None:
        """Raise _Diverged when agent i's state is non-finite or out of bounds."""
        if not (
            np.all(np.isfinite(state.q))
            and np.all(np.isfinite(state.nu))
            and np.max(np.abs(state.q)) <= self.max_position
            and np.max(np.abs(state.nu)) <= self.max_velocity
        ):
            raise _Diverged(t, f"{self.agents[i].name}: state became non-finite or unbounded")

    def sense(self, states: list[Any], t: float | None = None, margin: float = 0.0) -> list[Any]:
        """Distances and repulsion at ``states``; with ``t``, a true trajectory point.

        ``margin`` senses that much beyond the fields' reach (for the logs; the
        repulsion is the same). Returns the contacts.
        """
        if self.avoidance is None:
            return []
        key = b"".join(state.q.tobytes() + state.qdot.tobytes() for state in states)
        key += np.float64(margin).tobytes()
        if key != self._sensed_key:
            self.avoidance.update([s.q for s in states], [s.qdot for s in states], margin)
            self._sensed_key = key
        contacts = self.avoidance.contacts
        if t is not None:
            for c in contacts:
                best = self.pair_minimum.get((c.a, c.b))
                if best is None or c.distance < best[0]:
                    self.pair_minimum[(c.a, c.b)] = (c.distance, t)
        return contacts

    def inputs(
        self,
        states: list[Any],
        modes: list[Any] | None = None,
        t: float | None = None,
        margin: float = 0.0,
    ) -> list[Array]:
        """τ of every agent. Team agents get their neighbours' z and nothing else.

        With avoidance, every agent first senses the others' geometry
        (``margin``: see :meth:`sense`).
        """
        self.sense(states, t, margin)
        modes = self.modes if modes is None else modes
        z = {
            self.agents[i].name: self.agents[i].controller.compute_cooperative_variable(  # type: ignore[attr-defined]
                states[i].q
            )
            for i in self.cooperative
        }
        taus = []
        for i, agent in enumerate(self.agents):
            controller = agent.controller
            if i in self.cooperative:
                local = {name: z[name] for name in controller.neighbours}  # type: ignore[attr-defined]
                taus.append(controller.compute_input(states[i], modes[i], local))  # type: ignore[call-arg]
            else:
                taus.append(controller.compute_input(states[i], modes[i]))
        return taus

    def rhs(self, t: float, x: Array) -> Array:
        self.evaluations += 1
        if not np.all(np.isfinite(x)):
            raise _Diverged(t, "state became non-finite")
        states = [self.reduce(i, x) for i in range(len(self.agents))]
        return self.plant_rhs_from(states, self.inputs(states))

    def plant_rhs(self, x: Array, taus: list[Array]) -> Array:
        self.evaluations += 1
        dx = np.empty(self.size)
        for i, agent in enumerate(self.agents):
            state = self.reduce(i, x)
            qdot, p_t_dot = agent.model.dynamics(state, taus[i])
            sq, sp = self.slices[i]
            dx[sq] = qdot
            dx[sp] = p_t_dot
        return dx

    def guards(self, i: int, t: float, state_of: Callable[[int], Any]) -> Array:
        """Guards of agent i; a team agent's guards also see its neighbours' z."""
        controller = self.agents[i].controller
        if i in self.cooperative:
            neighbour_z = {
                name: self.agents[self.index[name]].controller.compute_cooperative_variable(  # type: ignore[attr-defined]
                    state_of(self.index[name]).q
                )
                for name in controller.neighbours  # type: ignore[attr-defined]
            }
            return controller.compute_guards(t, state_of(i), self.modes[i], neighbour_z)  # type: ignore[call-arg]
        return controller.compute_guards(t, state_of(i), self.modes[i])

    def settle_modes(
        self, t: float, x: Array, events: list[SwitchEvent], states: list[Any] | None = None
    ) -> bool:
        """Apply every transition whose guard is already positive at (t, x).

        ``states`` may hold the agents' reduced states at x (reused, not recomputed).
        """
        changed = False
        known: dict[int, Any] = dict(enumerate(states)) if states is not None else {}

        def state_of(j: int) -> Any:
            if j not in known:
                known[j] = self.reduce(j, x)
            return known[j]

        for i, agent in enumerate(self.agents):
            controller = agent.controller
            if not controller.guard_names:
                continue
            state = state_of(i)
            for _ in range(_MAX_INSTANT_TRANSITIONS):
                guards = self.guards(i, t, state_of)
                firing = np.flatnonzero(guards > 0.0)
                if firing.size == 0:
                    break
                self._apply(i, t, state, int(firing[0]), events)
                changed = True
            else:
                raise RuntimeError(f"{agent.name}: guards keep firing at t = {t}")
        return changed

    def plant_rhs_from(self, states: list[Any], taus: list[Array]) -> Array:
        """Plant right-hand side from already reduced states."""
        dx = np.empty(self.size)
        for i, agent in enumerate(self.agents):
            qdot, p_t_dot = agent.model.dynamics(states[i], taus[i])
            sq, sp = self.slices[i]
            dx[sq] = qdot
            dx[sp] = p_t_dot
        return dx

    def _apply(self, i: int, t: float, state: Any, guard: int, events: list[SwitchEvent]) -> None:
        controller = self.agents[i].controller
        before = controller.branch_code(self.modes[i])
        self.modes[i] = controller.transition(t, state, self.modes[i], guard)
        events.append(
            SwitchEvent(
                time=float(t),
                agent=self.agents[i].name,
                guard=controller.guard_names[guard],
                branch_before=before,
                branch_after=controller.branch_code(self.modes[i]),
            )
        )


def simulate(
    agents: Sequence[Agent],
    options: SimulationOptions,
    progress: ProgressCallback | None = None,
    graph: Any = None,
    avoidance: Any = None,
) -> SimulationResult:
    """Simulate the closed loop of every agent.

    Args:
        agents: the robots (their names must be unique).
        options: duration, mode and tolerances.
        progress: called now and then with the simulated time [s].
        graph: the team's :class:`~nhpbc.team.CommunicationGraph`, to log the
            coupling potential V_c, the team Lyapunov function Σ H_d,i + V_c
            and the edge errors (the agents' controllers carry their own
            local views of it).
        avoidance: an :class:`~nhpbc.collision.Avoidance` over the same
            agents, in the same order: distances are sensed before each
            evaluation of the laws (the repulsion of agents that react) and
            logged (``result.avoidance``).

    Returns:
        The logs on the grid ``0, 1/log_rate, ..., duration``. A run whose
        state blows up stops there and says so in ``failure``; it is a
        result, not an exception.
    """
    names = [agent.name for agent in agents]
    if len(set(names)) != len(names):
        raise ConfigurationError("agents", "agent names must be unique")
    if avoidance is not None and list(avoidance.names) != names:
        raise ConfigurationError("avoidance", "the avoidance layer's agents differ from the run's")
    team = _Team(agents, options, avoidance)
    start = time.perf_counter()
    if options.control_rate is None:
        samples, failure, failed_at, events = _run_continuous(team, options, progress)
    else:
        samples, failure, failed_at, events = _run_sampled(team, options, progress)
    result = _assemble(team, samples, events, graph)
    result.wall_time = time.perf_counter() - start
    result.failure = failure
    result.failed_at = failed_at
    result.mode = "continuous" if options.control_rate is None else "sampled"
    result.rhs_evaluations = team.evaluations
    return result


def _log_grid(options: SimulationOptions) -> Array:
    count = int(np.floor(options.duration * options.log_rate + 1e-9)) + 1
    grid = np.arange(count) / options.log_rate
    grid = grid[grid <= options.duration]  # 1/log_rate may round above the duration
    if grid[-1] < options.duration - 1e-12 * max(1.0, options.duration):
        grid = np.append(grid, options.duration)
    return grid


# One logged sample: time, state vector, and each agent's mode and segment index.
_Sample = tuple[float, Array, list[Any], list[int]]


def _run_continuous(
    team: _Team, options: SimulationOptions, progress: ProgressCallback | None
) -> tuple[list[_Sample], str | None, float | None, list[SwitchEvent]]:
    grid = _log_grid(options)
    x = team.initial_state()
    t = 0.0
    events: list[SwitchEvent] = []
    samples: list[_Sample] = []
    segments = [0] * len(team.agents)
    team.modes = [
        agent.controller.initial_mode(0.0, team.reduce(i, x)) for i, agent in enumerate(team.agents)
    ]
    guard_index = [
        (i, j)
        for i, agent in enumerate(team.agents)
        for j in range(len(agent.controller.guard_names))
    ]
    # solve_ivp calls every event function at the same (t, x) after each
    # step: reduce each agent and evaluate its guards once per step.
    cache: dict[str, Any] = {"key": None, "states": {}, "guards": {}}

    def _at(tt: float, xx: Array) -> dict[str, Any]:
        # The number of mode changes is part of the key: a restart at the
        # event point must not see the guards of the previous mode.
        key = (tt, xx.tobytes(), len(events))
        if cache["key"] != key:
            cache.update(key=key, states={}, guards={})
        return cache

    def state_at(i: int, tt: float, xx: Array) -> Any:
        states = _at(tt, xx)["states"]
        if i not in states:
            states[i] = team.reduce(i, xx)
        return states[i]

    def guard_value(i: int, j: int, tt: float, xx: Array) -> float:
        guards = _at(tt, xx)["guards"]
        if i not in guards:
            guards[i] = team.guards(i, tt, lambda j: state_at(j, tt, xx))
        return float(guards[i][j])

    def make_event(i: int, j: int) -> Callable[[float, Array], float]:
        def event(tt: float, xx: Array) -> float:
            return guard_value(i, j, tt, xx)

        event.terminal = True  # type: ignore[attr-defined]
        event.direction = 1.0  # type: ignore[attr-defined]
        return event

    def divergence(tt: float, xx: Array) -> float:
        # Positive once a coordinate or a reduced velocity leaves its bound.
        # Called after every accepted step: distances are monitored here too.
        if team.avoidance is not None:
            team.sense([state_at(i, tt, xx) for i in range(len(team.agents))], tt)
        worst = -1.0
        for i in range(len(team.agents)):
            state = state_at(i, tt, xx)
            worst = max(
                worst,
                float(np.max(np.abs(state.q))) / team.max_position - 1.0,
                float(np.max(np.abs(state.nu))) / team.max_velocity - 1.0,
            )
        return worst

    divergence.terminal = True  # type: ignore[attr-defined]
    divergence.direction = 1.0  # type: ignore[attr-defined]
    event_functions = [make_event(i, j) for i, j in guard_index] + [divergence]
    next_log = 0
    failure: str | None = None
    failed_at: float | None = None

    def rhs(tt: float, xx: Array) -> Array:
        if progress is not None and team.evaluations % 200 == 0:
            progress(tt)
        return team.rhs(tt, xx)

    while True:
        before = list(team.modes)
        team.settle_modes(t, x, events)
        for i, mode in enumerate(team.modes):
            if mode is not before[i]:
                segments[i] += 1
        t_eval = grid[next_log:]
        if t_eval.size and t_eval[0] < t:
            t_eval = t_eval[t_eval >= t]
        try:
            solution = solve_ivp(
                rhs,
                (t, options.duration),
                x,
                method=options.method,
                t_eval=t_eval,
                events=event_functions,
                rtol=options.rtol,
                atol=options.atol,
            )
        except _Diverged as error:
            # Non-finite values inside a step: keep what was logged before.
            if not samples:
                samples.append((t, x.copy(), list(team.modes), list(segments)))
            failure, failed_at = str(error), error.t
            break
        for k, tk in enumerate(solution.t):
            samples.append((float(tk), solution.y[:, k].copy(), list(team.modes), list(segments)))
        # With t_eval, solve_ivp returns a list when no log point fell in the segment.
        next_log += len(solution.t)
        if solution.status == -1:
            failure, failed_at = (
                f"integrator failed: {solution.message}",
                float(samples[-1][0] if samples else t),
            )
            break
        if solution.status == 0:
            break
        # A terminal event: find the earliest one and switch that agent's mode.
        first = min((float(times[0]), e) for e, times in enumerate(solution.t_events) if times.size)
        t_event, e = first
        if e == len(guard_index):
            x_end = solution.y_events[e][0]
            samples.append((t_event, x_end.copy(), list(team.modes), list(segments)))
            failure, failed_at = "state left its bounds (max_position / max_velocity)", t_event
            break
        i, j = guard_index[e]
        x = solution.y_events[e][0].copy()
        t = t_event
        team._apply(i, t, team.reduce(i, x), j, events)
        segments[i] += 1
        if t >= options.duration:
            break
    if progress is not None:
        progress(samples[-1][0] if samples else 0.0)
    return samples, failure, failed_at, events


def _run_sampled(
    team: _Team, options: SimulationOptions, progress: ProgressCallback | None
) -> tuple[list[_Sample], str | None, float | None, list[SwitchEvent]]:
    assert options.control_rate is not None
    period = 1.0 / options.control_rate
    steps = int(round(options.duration * options.control_rate))
    if abs(steps * period - options.duration) > 1e-9 * options.duration:
        raise ConfigurationError(
            "control_rate", "duration must be a whole number of control periods"
        )
    log_every = max(1, int(round(options.control_rate / options.log_rate)))
    h = period / options.substeps
    x = team.initial_state()
    events: list[SwitchEvent] = []
    samples: list[_Sample] = []
    segments = [0] * len(team.agents)
    team.modes = [
        agent.controller.initial_mode(0.0, team.reduce(i, x)) for i, agent in enumerate(team.agents)
    ]
    failure: str | None = None
    failed_at: float | None = None
    for step in range(steps + 1):
        t = step * period
        # One reduced state per agent and sample, shared by the divergence
        # check, the guards, the law and the first Runge-Kutta stage.
        states = [team.reduce(i, x) for i in range(len(team.agents))]
        try:
            for i, state in enumerate(states):
                team.check(t, i, state)
        except _Diverged as error:
            failure, failed_at = str(error), error.t
            break
        before = list(team.modes)
        team.settle_modes(t, x, events, states)
        for i, mode in enumerate(team.modes):
            if mode is not before[i]:
                segments[i] += 1
        if step % log_every == 0 or step == steps:
            samples.append((t, x.copy(), list(team.modes), list(segments)))
        if step == steps:
            break
        taus = team.inputs(states, t=t)
        for substep in range(options.substeps):
            if substep == 0:
                team.evaluations += 1
                k1 = team.plant_rhs_from(states, taus)
            else:
                k1 = team.plant_rhs(x, taus)
            k2 = team.plant_rhs(x + 0.5 * h * k1, taus)
            k3 = team.plant_rhs(x + 0.5 * h * k2, taus)
            k4 = team.plant_rhs(x + h * k3, taus)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if progress is not None and step % 500 == 0:
            progress(t)
    if progress is not None:
        progress(samples[-1][0] if samples else 0.0)
    return samples, failure, failed_at, events


def _assemble(
    team: _Team, samples: list[_Sample], events: list[SwitchEvent], graph: Any = None
) -> SimulationResult:
    t = np.array([s[0] for s in samples])
    rows = len(samples)
    arrays: list[dict[str, Array]] = []
    for agent in team.agents:
        model = agent.model
        r = model.n - model.k
        arrays.append(
            {
                "q": np.empty((rows, model.n)),
                "nu": np.empty((rows, r)),
                "p_t": np.empty((rows, r)),
                "p": np.empty((rows, model.n)),
                "tau": np.empty((rows, model.m)),
                "H_d": np.empty(rows),
                "V_d": np.empty(rows),
                "branch": np.empty(rows, dtype=np.int64),
                "segment": np.empty(rows, dtype=np.int64),
                "residual": np.empty(rows),
                # Matching conditions only exist where F̃ cannot produce every force.
                "matching": np.full(rows, np.nan),
            }
        )
    check_matching = [
        hasattr(agent.controller, "compute_matching_residuals")
        and agent.model.m < agent.model.n - agent.model.k
        for agent in team.agents
    ]
    z_logs: dict[str, Array] = {}
    coupling = np.full(rows, np.nan)
    edge_logs: dict[str, Array] = {}
    avoidance = team.avoidance
    min_distance = np.full(rows, np.inf)
    pair_logs: dict[tuple[int, int], Array] = {}
    for row, (t_row, x, modes, segs) in enumerate(samples):
        states = [team.reduce(i, x) for i in range(len(team.agents))]
        # Log distances a little beyond the fields' reach: the closest
        # approach is then known even when no field acted.
        margin = avoidance.report_distance if avoidance is not None else 0.0
        taus = team.inputs(states, modes, t=t_row, margin=margin)
        if avoidance is not None:
            for c in avoidance.contacts:
                pair_logs.setdefault((c.a, c.b), np.full(rows, np.nan))[row] = c.distance
                min_distance[row] = min(min_distance[row], c.distance)
        z_now: dict[str, Array] = {}
        for i, agent in enumerate(team.agents):
            model, controller, log, state, mode = (
                agent.model,
                agent.controller,
                arrays[i],
                states[i],
                modes[i],
            )
            log["q"][row] = state.q
            log["nu"][row] = state.nu
            log["p_t"][row] = state.p_t
            log["p"][row] = state.p
            log["tau"][row] = taus[i]
            energy = controller.compute_energy(state, mode)
            log["H_d"][row] = energy.H_d
            log["V_d"][row] = energy.V_d
            log["branch"][row] = controller.branch_code(mode)
            log["segment"][row] = segs[i]
            res = model.constraint_residual(state.q, state.qdot)
            log["residual"][row] = float(np.max(np.abs(res))) if res.size else 0.0
            if check_matching[i]:
                kinetic, potential = controller.compute_matching_residuals(state, mode)  # type: ignore[attr-defined]
                log["matching"][row] = float(np.max(np.abs(np.concatenate([kinetic, potential]))))
            if i in team.cooperative:
                z = controller.compute_cooperative_variable(state.q)  # type: ignore[attr-defined]
                z_now[agent.name] = z
                z_logs.setdefault(agent.name, np.empty((rows, z.size)))[row] = z
        if graph is not None:
            coupling[row] = graph.potential(z_now)
            for key, value in graph.edge_errors(z_now).items():
                edge_logs.setdefault(key, np.empty(rows))[row] = value
    logs = {
        agent.name: AgentLog(
            a["q"],
            a["nu"],
            a["p_t"],
            a["p"],
            a["tau"],
            a["H_d"],
            a["V_d"],
            a["branch"],  # type: ignore[arg-type]
            a["segment"],  # type: ignore[arg-type]
            a["residual"],
            a["matching"],
            z_logs.get(agent.name),
        )
        for agent, a in zip(team.agents, arrays, strict=True)
    }
    team_log = None
    if graph is not None:
        members = [a.name for i, a in enumerate(team.agents) if i in team.cooperative]
        hamiltonians = np.sum([logs[name].H_d for name in members], axis=0)
        # A mode change of any member starts a new team segment (H_d may jump there).
        team_segment = np.asarray(
            np.sum([logs[name].segment for name in members], axis=0), dtype=np.int64
        )
        leader_logs = {
            leader.agent: np.linalg.norm(logs[leader.agent].z - leader.target, axis=1)  # type: ignore[operator]
            for leader in graph.leaders
        }
        team_log = TeamLog(
            coupling=coupling,
            lyapunov=hamiltonians + coupling,
            edge_errors=edge_logs,
            segment=team_segment,
            leader_errors=leader_logs,
        )
    avoidance_log = None
    if avoidance is not None:
        names = [agent.name for agent in team.agents]
        avoidance_log = AvoidanceLog(
            min_distance=min_distance,
            pair_distances={f"{names[a]}--{names[b]}": d for (a, b), d in pair_logs.items()},
            pair_minimum={
                (names[a], names[b]): value for (a, b), value in sorted(team.pair_minimum.items())
            },
            final_sources={name: avoidance.active_sources(i) for i, name in enumerate(names)},
            safety_margin=avoidance.safety_margin,
            reacting=[name for name, r in zip(names, avoidance.repulsions, strict=True) if r],
        )
    return SimulationResult(t=t, agents=logs, events=events, team=team_log, avoidance=avoidance_log)
