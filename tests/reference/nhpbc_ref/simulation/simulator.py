"""Closed-loop simulation of agents: continuous (events) or sampled (ZOH).

Continuous mode integrates the closed loop with :func:`scipy.integrate.solve_ivp`;
controller guards are located as terminal events and the integrator restarts
in the new mode, so no step straddles a switch.

Sampled mode is what a digital controller does: at each sample (rate
``control_rate``) the distances to the others are sensed, the guards are
checked and τ is computed, both with that sensing, and held (zero-order
hold); the plant is integrated across the sample period by classical
Runge–Kutta with ``substeps`` steps. Agents of one batchable model and law
are evaluated as groups (:mod:`nhpbc.simulation.groups`).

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
from .groups import MAX_INSTANT_TRANSITIONS, AgentGroup, PerAgentGroup
from .result import AgentLog, AvoidanceLog, SimulationResult, SwitchEvent, TeamLog

Array = npt.NDArray[np.float64]
ProgressCallback = Callable[[float], None]

#: Largest number of mode changes accepted at one instant (guards that keep
#: firing after a transition are a controller bug, not a result).
_MAX_INSTANT_TRANSITIONS = MAX_INSTANT_TRANSITIONS

#: Smallest group that ``batch: auto`` steps as one: measured faster than the
#: per-agent path from two members on (benchmarks/scaling.py); a lone agent
#: is cheaper through its own methods.
BATCH_THRESHOLD = 2

#: Teams larger than this log at :data:`LARGE_TEAM_LOG_RATE` unless told otherwise.
LARGE_TEAM = 100
LARGE_TEAM_LOG_RATE = 30.0


def log_rate_of(options: SimulationOptions, agents: int) -> float:
    """The log rate a run uses (see :class:`SimulationOptions`) [Hz]."""
    if options.log_rate is not None:
        return options.log_rate
    if agents > LARGE_TEAM:
        return LARGE_TEAM_LOG_RATE
    return options.control_rate if options.control_rate is not None else 100.0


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
        log_rate: rate of the logged samples [Hz]; None: the control rate
            (100 Hz in continuous mode), or :data:`LARGE_TEAM_LOG_RATE` for
            teams of more than :data:`LARGE_TEAM` agents. In sampled mode
            samples are logged every k-th control period, k the nearest
            whole number to control_rate / log_rate.
        rtol: relative tolerance of the continuous integrator.
        atol: absolute tolerance of the continuous integrator.
        method: solve_ivp method of the continuous integrator.
        substeps: RK4 steps per sample period in sampled mode.
        batch: sampled mode: ``"auto"`` steps groups of at least
            :data:`BATCH_THRESHOLD` agents of one batchable model and law
            together (:mod:`nhpbc.simulation.batch`), ``"always"`` also
            groups of one, ``"never"`` every agent alone. Batching changes
            results at round-off only (a test checks it).
        max_position: a coordinate beyond this magnitude counts as diverged.
        max_velocity: a reduced velocity beyond this magnitude counts as
            diverged (it also keeps a blowing-up run from grinding the
            integrator to ever smaller steps) [m/s or rad/s].
    """

    duration: float
    control_rate: float | None = None
    log_rate: float | None = None
    rtol: float = 1e-9
    atol: float = 1e-11
    method: str = "DOP853"
    substeps: int = 1
    batch: str = "auto"
    max_position: float = 1e6
    max_velocity: float = 1e3

    def __post_init__(self) -> None:
        check_positive(self.duration, "duration")
        if self.log_rate is not None:
            check_positive(self.log_rate, "log_rate")
        if self.batch not in ("auto", "always", "never"):
            raise ConfigurationError(
                "integrator.batch", f"unknown value '{self.batch}'", "use auto, always or never"
            )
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
        self,
        agents: Sequence[Agent],
        options: SimulationOptions,
        avoidance: Any = None,
        graph: Any = None,
    ) -> None:
        self.agents = list(agents)
        self.avoidance = avoidance
        self.graph = graph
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
        self._sizes = [agent.model.n for agent in self.agents]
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

    @property
    def dim(self) -> int:
        """ℓ, the size of the team's cooperative variables (0 without a team)."""
        if self.graph is not None:
            return int(self.graph.dim)
        for i in sorted(self.cooperative):
            agent = self.agents[i]
            return int(agent.controller.compute_cooperative_variable(agent.q0).size)  # type: ignore[attr-defined]
        return 0

    # -- groups (sampled mode) -------------------------------------------------

    def build_groups(self, batch: str = "auto") -> list[AgentGroup]:
        """The agents in groups: batched where allowed (``batch``), else one per agent.

        Groups are ordered by their first member; every agent is in exactly one.
        """
        from .arm_group import ArmGroup
        from .batch import WheeledGoalGroup, WheeledTeamGroup
        from .underactuated_group import UnderactuatedGroup

        offsets = [sq.start for sq, _ in self.slices]
        kinds: dict[tuple[Any, ...], list[int]] = {}
        if batch != "never":
            for i, agent in enumerate(self.agents):
                if WheeledTeamGroup.accepts(agent) and i in self.cooperative:
                    key: tuple[Any, ...] = (WheeledTeamGroup, _batch_signature(agent))
                elif WheeledGoalGroup.accepts(agent):
                    key = (WheeledGoalGroup, _batch_signature(agent))
                elif ArmGroup.accepts(agent) and not self._reacts(i):
                    key = (ArmGroup, agent.model.n)
                elif UnderactuatedGroup.accepts(agent) and not self._reacts(i):
                    key = (UnderactuatedGroup, (type(agent.model), agent.model.n))
                else:
                    continue
                kinds.setdefault(key, []).append(i)
        smallest = 1 if batch == "always" else BATCH_THRESHOLD
        grouped: dict[int, AgentGroup] = {}
        batched: set[int] = set()
        for (kind, _), members in kinds.items():
            if len(members) < smallest:
                continue
            group = kind(
                [self.agents[i] for i in members],
                members,
                [offsets[i] for i in members],
                self.index,
                self.dim,
            )
            if self.avoidance is not None:
                group.attach_avoidance(self.avoidance)
            grouped[members[0]] = group
            batched.update(members)
        groups: list[AgentGroup] = []
        for i, agent in enumerate(self.agents):
            if i in grouped:
                groups.append(grouped[i])
            elif i not in batched:
                groups.append(PerAgentGroup(agent, i, offsets[i], self.index))
        self.batched = batched
        return groups

    def _reacts(self, i: int) -> bool:
        """Agent i's controller reacts to the sensed repulsion."""
        return self.avoidance is not None and self.avoidance.repulsions[i] is not None

    def first_diverged(self, groups: list[AgentGroup], states: list[Any]) -> int | None:
        """Team index of the first agent whose state is non-finite or out of bounds."""
        worst: int | None = None
        for group, state in zip(groups, states, strict=True):
            q = group.positions(state)
            _, nu = group.velocities(state)
            bad = ~(
                np.all(np.isfinite(q), axis=1)
                & np.all(np.isfinite(nu), axis=1)
                & (np.max(np.abs(q), axis=1) <= self.max_position)
                & (np.max(np.abs(nu), axis=1, initial=0.0) <= self.max_velocity)
            )
            if np.any(bad):
                first = int(group.members[np.flatnonzero(bad)[0]])
                worst = first if worst is None else min(worst, first)
        return worst

    def cooperative_array(self, groups: list[AgentGroup], states: list[Any]) -> Array | None:
        """Every agent's z [N, ℓ] (NaN rows for agents without one); None without a team."""
        if not self.cooperative:
            return None
        z = np.full((len(self.agents), self.dim), np.nan)
        for group, state in zip(groups, states, strict=True):
            if group.cooperative:
                z[group.members] = group.cooperative_variables(state)
        return z

    def sense_groups(
        self, groups: list[AgentGroup], states: list[Any], t: float, margin: float
    ) -> None:
        """Sense distances at the groups' states (a true trajectory point at ``t``)."""
        if self.avoidance is None:
            return
        from ..collision.avoidance import AgentRows

        sizes = self._sizes
        width = max(sizes)
        q_rows = np.zeros((len(self.agents), width))
        qdot_rows = np.zeros((len(self.agents), width))
        for group, state in zip(groups, states, strict=True):  # one block per group
            qdot, _ = group.velocities(state)
            q_rows[group.members, : group.n] = group.positions(state)
            qdot_rows[group.members, : group.n] = qdot
        self.avoidance.update(
            AgentRows(q_rows, sizes), AgentRows(qdot_rows, sizes), margin, skip=self.batched
        )
        for c in self.avoidance.contacts:
            best = self.pair_minimum.get((c.a, c.b))
            if best is None or c.distance < best[0]:
                self.pair_minimum[(c.a, c.b)] = (c.distance, t)

    def derivative(self, groups: list[AgentGroup], states: list[Any], taus: list[Array]) -> Array:
        """Team ẋ from the groups' states under the held inputs."""
        self.evaluations += 1
        dx = np.empty(self.size)
        for group, state, tau in zip(groups, states, taus, strict=True):
            qdot, p_t_dot = group.dynamics(state, tau)
            group.write(dx, qdot, p_t_dot)
        return dx

    def rk4(
        self,
        groups: list[AgentGroup],
        x: Array,
        states: list[Any],
        taus: list[Array],
        h: float,
        substeps: int,
    ) -> Array:
        """Classical Runge–Kutta over one sample period with τ held."""

        def at(xx: Array) -> list[Any]:
            return [group.evaluate(xx) for group in groups]

        for substep in range(substeps):
            k1 = self.derivative(groups, states if substep == 0 else at(x), taus)
            k2 = self.derivative(groups, at(x + 0.5 * h * k1), taus)
            k3 = self.derivative(groups, at(x + 0.5 * h * k2), taus)
            k4 = self.derivative(groups, at(x + h * k3), taus)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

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
            if states[i] is None:  # logged elsewhere (see _assemble)
                taus.append(None)
            elif i in self.cooperative:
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


def _batch_signature(agent: Agent) -> tuple[Any, ...]:
    """What agents must share to be batched together: model class, actuation, damping kind."""
    model = agent.model
    law = getattr(agent.controller, "law", agent.controller)
    actuation = getattr(model, "actuation", "differential")
    return (type(model), actuation, law.B is None)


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
    team = _Team(agents, options, avoidance, graph)
    start = time.perf_counter()
    if options.control_rate is None:
        samples, failure, failed_at, events = _run_continuous(team, options, progress)
        result = _assemble(team, samples, events, graph)
    else:
        result, failure, failed_at = _run_sampled(team, options, progress)
    result.wall_time = time.perf_counter() - start
    result.failure = failure
    result.failed_at = failed_at
    result.mode = "continuous" if options.control_rate is None else "sampled"
    result.rhs_evaluations = team.evaluations
    return result


def _log_grid(options: SimulationOptions, rate: float) -> Array:
    count = int(np.floor(options.duration * rate + 1e-9)) + 1
    grid = np.arange(count) / rate
    grid = grid[grid <= options.duration]  # 1/log_rate may round above the duration
    if grid[-1] < options.duration - 1e-12 * max(1.0, options.duration):
        grid = np.append(grid, options.duration)
    return grid


# One logged sample: time, state vector, and each agent's mode and segment index.
_Sample = tuple[float, Array, list[Any], list[int]]


def _run_continuous(
    team: _Team, options: SimulationOptions, progress: ProgressCallback | None
) -> tuple[list[_Sample], str | None, float | None, list[SwitchEvent]]:
    grid = _log_grid(options, log_rate_of(options, len(team.agents)))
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
) -> tuple[SimulationResult, str | None, float | None]:
    """The ZOH loop over the team's groups; logs are written as the run goes."""
    assert options.control_rate is not None
    period = 1.0 / options.control_rate
    steps = int(round(options.duration * options.control_rate))
    if abs(steps * period - options.duration) > 1e-9 * options.duration:
        raise ConfigurationError(
            "control_rate", "duration must be a whole number of control periods"
        )
    rate = log_rate_of(options, len(team.agents))
    log_every = max(1, int(round(options.control_rate / rate)))
    rows = len(range(0, steps + 1, log_every)) + (1 if steps % log_every else 0)
    h = period / options.substeps
    groups = team.build_groups(options.batch)
    recorder = _Recorder(team, groups, rows)
    x = team.initial_state()
    events: list[SwitchEvent] = []
    states = [group.evaluate(x) for group in groups]
    modes = [group.initial_modes(0.0, state) for group, state in zip(groups, states, strict=True)]
    segments = [np.zeros(len(group), dtype=np.int64) for group in groups]
    failure: str | None = None
    failed_at: float | None = None
    margin = team.avoidance.report_distance if team.avoidance is not None else 0.0
    for step in range(steps + 1):
        t = step * period
        if step:
            # One reduced state per group and sample, shared by the divergence
            # check, the guards, the law and the first Runge-Kutta stage.
            states = [group.evaluate(x) for group in groups]
        bad = team.first_diverged(groups, states)
        if bad is not None:
            failure, failed_at = f"{team.agents[bad].name}: state became non-finite or unbounded", t
            break
        z = team.cooperative_array(groups, states)
        # Sense first: the guards and the law see the others where they are now.
        logged = step % log_every == 0 or step == steps
        team.sense_groups(groups, states, t, margin if logged else 0.0)
        for g, (group, state) in enumerate(zip(groups, states, strict=True)):
            for j, guard, before, after in group.settle(t, state, modes[g], z):
                segments[g][j] += 1
                events.append(SwitchEvent(float(t), group.agents[j].name, guard, before, after))
        taus = [
            group.inputs(state, modes[g], z, t)
            for g, (group, state) in enumerate(zip(groups, states, strict=True))
        ]
        if logged:
            recorder.record(t, states, taus, modes, segments, z)
        if step == steps:
            break
        x = team.rk4(groups, x, states, taus, h, options.substeps)
        if progress is not None and step % 500 == 0:
            progress(t)
    if progress is not None:
        progress(recorder.last_time)
    result = recorder.result(events)
    return result, failure, failed_at


class _Recorder:
    """Preallocated logs of a sampled run, one block of arrays per group."""

    def __init__(self, team: _Team, groups: list[AgentGroup], rows: int) -> None:
        self.team = team
        self.groups = groups
        self.rows = rows
        self.row = 0
        self.t = np.empty(rows)
        self.blocks = []
        dim = team.dim
        for group in groups:
            count = len(group)
            self.blocks.append(
                {
                    "q": np.empty((rows, count, group.n)),
                    "nu": np.empty((rows, count, group.r)),
                    "p_t": np.empty((rows, count, group.r)),
                    "p": np.empty((rows, count, group.n)),
                    "tau": np.empty((rows, count, group.m)),
                    "H_d": np.empty((rows, count)),
                    "V_d": np.empty((rows, count)),
                    "branch": np.empty((rows, count), dtype=np.int64),
                    "segment": np.empty((rows, count), dtype=np.int64),
                    "residual": np.empty((rows, count)),
                    "matching": np.empty((rows, count)),
                    "z": np.empty((rows, count, dim)) if group.cooperative and dim else None,
                }
            )
        graph = team.graph
        self.edges = None
        if graph is not None:
            index = team.index
            self.edges = (
                np.array([index[e.tail] for e in graph.edges], dtype=np.int64),
                np.array([index[e.head] for e in graph.edges], dtype=np.int64),
                np.array([e.weight for e in graph.edges]).reshape(-1, dim, dim),
                np.array([e.offset for e in graph.edges]).reshape(-1, dim),
                np.array([index[ld.agent] for ld in graph.leaders], dtype=np.int64),
                np.array([ld.gain for ld in graph.leaders]).reshape(-1, dim, dim),
                np.array([ld.target for ld in graph.leaders]).reshape(-1, dim),
            )
            self.coupling = np.full(rows, np.nan)
            self.edge_errors = np.empty((rows, len(graph.edges)))
        self.min_distance = np.full(rows, np.inf)
        self.pair_logs: dict[tuple[int, int], Array] = {}

    @property
    def last_time(self) -> float:
        """Time of the last logged sample [s]."""
        return float(self.t[self.row - 1]) if self.row else 0.0

    def record(
        self,
        t: float,
        states: list[Any],
        taus: list[Array],
        modes: list[Any],
        segments: list[npt.NDArray[np.int64]],
        z: Array | None,
    ) -> None:
        """Write one log sample (τ as applied; energies after the law at this state)."""
        row = self.row
        self.t[row] = t
        for group, block, state, tau, mode, segment in zip(
            self.groups, self.blocks, states, taus, modes, segments, strict=True
        ):
            block["q"][row] = group.positions(state)
            qdot, nu = group.velocities(state)
            block["nu"][row] = nu
            block["p_t"][row] = group.reduced_momenta(state)
            block["p"][row] = group.momenta(state)
            block["tau"][row] = tau
            H_d, V_d = group.energies(state, mode)
            block["H_d"][row] = H_d
            block["V_d"][row] = V_d
            block["branch"][row] = group.branch_codes(mode)
            block["segment"][row] = segment
            block["residual"][row] = group.residuals(state)
            block["matching"][row] = group.matching(state, mode)
            if block["z"] is not None:
                assert z is not None
                block["z"][row] = z[group.members]
        if self.edges is not None and z is not None:
            tails, heads, W, offsets, leaders, gains, targets = self.edges
            e = z[heads] - z[tails] - offsets
            value = 0.5 * float(np.einsum("ea,eab,eb->", e, W, e))
            if leaders.size:
                el = z[leaders] - targets
                value += 0.5 * float(np.einsum("ea,eab,eb->", el, gains, el))
            self.coupling[row] = value
            self.edge_errors[row] = np.linalg.norm(e, axis=1)
        avoidance = self.team.avoidance
        if avoidance is not None:
            for c in avoidance.contacts:
                log = self.pair_logs.get((c.a, c.b))
                if log is None:
                    log = self.pair_logs[(c.a, c.b)] = np.full(self.rows, np.nan)
                log[row] = c.distance
                if c.distance < self.min_distance[row]:
                    self.min_distance[row] = c.distance
        self.row += 1

    def result(self, events: list[SwitchEvent]) -> SimulationResult:
        """The logs up to the last sample written."""
        rows = self.row
        team = self.team
        logs: dict[str, AgentLog] = {}
        for group, block in zip(self.groups, self.blocks, strict=True):
            for j, agent in enumerate(group.agents):
                logs[agent.name] = AgentLog(
                    block["q"][:rows, j],
                    block["nu"][:rows, j],
                    block["p_t"][:rows, j],
                    block["p"][:rows, j],
                    block["tau"][:rows, j],
                    block["H_d"][:rows, j],
                    block["V_d"][:rows, j],
                    block["branch"][:rows, j],
                    block["segment"][:rows, j],
                    block["residual"][:rows, j],
                    block["matching"][:rows, j],
                    None if block["z"] is None else block["z"][:rows, j],
                )
        logs = {agent.name: logs[agent.name] for agent in team.agents}  # team order
        team_log = None
        graph = team.graph
        if graph is not None:
            coupling = self.coupling[:rows]
            team_log = _team_log(
                team,
                logs,
                coupling,
                {edge.key: self.edge_errors[:rows, k] for k, edge in enumerate(graph.edges)},
            )
        avoidance_log = None
        if team.avoidance is not None:
            avoidance_log = _avoidance_log(
                team, self.min_distance[:rows], {k: v[:rows] for k, v in self.pair_logs.items()}
            )
        return SimulationResult(
            t=self.t[:rows].copy(),
            agents=logs,
            events=events,
            team=team_log,
            avoidance=avoidance_log,
        )


def _team_log(
    team: _Team, logs: dict[str, AgentLog], coupling: Array, edge_logs: dict[str, Array]
) -> TeamLog:
    graph = team.graph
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
    return TeamLog(
        coupling=coupling,
        lyapunov=hamiltonians + coupling,
        edge_errors=edge_logs,
        segment=team_segment,
        leader_errors=leader_logs,
    )


def _avoidance_log(
    team: _Team, min_distance: Array, pair_logs: dict[tuple[int, int], Array]
) -> AvoidanceLog:
    avoidance = team.avoidance
    names = [agent.name for agent in team.agents]
    return AvoidanceLog(
        min_distance=min_distance,
        pair_distances={f"{names[a]}--{names[b]}": d for (a, b), d in pair_logs.items()},
        pair_minimum={
            (names[a], names[b]): value for (a, b), value in sorted(team.pair_minimum.items())
        },
        final_sources=dict(zip(names, avoidance.all_active_sources(), strict=True)),
        safety_margin=avoidance.safety_margin,
        reacting=[name for name, r in zip(names, avoidance.repulsions, strict=True) if r],
    )


def _log_rows_batched(team: _Team, samples: list[_Sample]) -> dict[int, dict[str, Array]]:
    """Logs of the agents a batched group can evaluate, every sample at once.

    The rows of one agent are the members of a group (same law, one state
    per sample, each with its own mode): τ, H_d, V_d and the rest in one
    evaluation instead of one per sample. Agents in a team or with
    avoidance keep the per-sample path (their law needs others' states), and
    so do arms (their cost per row is Pinocchio's, batched or not).
    """
    from .batch import GoalModes, WheeledGoalGroup
    from .underactuated_group import UnderactuatedGroup

    out: dict[int, dict[str, Array]] = {}
    rows = len(samples)
    if rows == 0:
        return out
    for i, agent in enumerate(team.agents):
        if i in team.cooperative:
            continue
        modes: Any = [s[2][i] for s in samples]
        if WheeledGoalGroup.accepts(agent):
            kind: type[AgentGroup] = WheeledGoalGroup
            modes = GoalModes.of(modes)
        elif UnderactuatedGroup.accepts(agent):
            kind = UnderactuatedGroup
        else:
            continue
        sq, sp = team.slices[i]
        width = agent.model.n + agent.model.n - agent.model.k
        X = np.concatenate([np.concatenate([x[sq], x[sp]]) for _, x, _, _ in samples])
        group = kind([agent] * rows, [i] * rows, np.arange(rows) * width)  # type: ignore[call-arg]
        state = group.evaluate(X)
        tau = group.inputs(state, modes, None, 0.0)
        H_d, V_d = group.energies(state, modes)
        _, nu = group.velocities(state)
        out[i] = {
            "q": group.positions(state),
            "nu": nu,
            "p_t": group.reduced_momenta(state),
            "p": group.momenta(state),
            "tau": tau,
            "H_d": H_d,
            "V_d": V_d,
            "branch": group.branch_codes(modes),
            "residual": group.residuals(state),
            "matching": group.matching(state, modes),
        }
    return out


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
    # Agents whose law a batched group evaluates: all their rows at once.
    batched = {} if avoidance is not None else _log_rows_batched(team, samples)
    for i, block in batched.items():
        for key, values in block.items():
            arrays[i][key][:] = values
        arrays[i]["segment"][:] = [s[3][i] for s in samples]
    for row, (t_row, x, modes, segs) in enumerate(samples):
        states = [None if i in batched else team.reduce(i, x) for i in range(len(team.agents))]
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
            if i in batched:
                continue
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
        team_log = _team_log(team, logs, coupling, edge_logs)
    avoidance_log = None
    if avoidance is not None:
        avoidance_log = _avoidance_log(team, min_distance, pair_logs)
    return SimulationResult(t=t, agents=logs, events=events, team=team_log, avoidance=avoidance_log)
