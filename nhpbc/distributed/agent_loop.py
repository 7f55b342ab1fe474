"""One process of a distributed run: its agents' plants and laws, fed over zenoh.

The loop is :func:`nhpbc.simulation.sampled.sample_loop`, the one every
sampled run uses, restricted to the agents this process hosts and given a
:class:`~nhpbc.simulation.sampled.SampleExchange` that trades messages
with the other processes: the same
:class:`~nhpbc.simulation.team.Team` and groups (``build_groups(only=...)``),
the same sensing, guards, laws, Runge–Kutta step and log writer. What the
single process reads from its own state vector, this one reads from its
neighbours' messages of the same control sample: their z (the rows of the
team's z that the hosted laws read) and, with avoidance, their pose and
velocity (the rows of the sensing).

A team whose law sends steering vectors (wheeled members under the one-hop
law, docs/theory.md §9.6) makes two exchanges per control sample, because
b_j depends on the z of j's neighbours at that same sample: (1) publish z
(and pose), gather the neighbours' z; (2) settle the guards, compute the
hosted wheeled members' b from the team's z as held here, publish b on its
own key, gather the neighbours' b of that sample; then τ. Rows of agents
that send no b are zero, as in :meth:`Team.steering_array`.

Two ways to pace it:

- ``lockstep``: simulated time. At sample k the process publishes its
  agents' sample k and waits until it holds sample k of every neighbour it
  listens to. The result equals ``nhpbc run`` of the scenario to round-off.
  A process can be at most one sample ahead of a neighbour, so messages are
  kept by sequence number; a heartbeat thread sends its last two samples
  again every :data:`RESEND` seconds (a subscriber that joined late gets
  them, and a process that is waiting on a third, or still computing, shows
  it is alive).
- ``realtime``: sample k starts at ``start + k / control_rate`` on the wall
  clock; each law uses the newest message from each neighbour that has
  arrived (:class:`~nhpbc.network.inbox.Inbox`), its initial value before the
  first. Latencies, losses and deadline misses are measured.

A neighbour is silent when one of its keys that this process reads (z,
b, pose) has brought nothing for ``network.timeout`` seconds (wall clock; in
lockstep any message counts, resent ones too, since a live neighbour may
itself be waiting; a key never heard from counts after
:data:`STARTUP_GRACE`), and it has not sent the run's last sample on every
such key (then it has finished). A silent neighbour is dropped: its edges
leave the hosted laws (an exact zero: their weights, or for an agent
stepped on its own the z that makes its error zero; its b becomes zero),
its last pose stays as an obstacle at rest, and it is reported with the
sample at which it was dropped (``failed_at``).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..exceptions import ConfigurationError
from ..network.inbox import Message, encode
from ..simulation.groups import AgentGroup, FamilyGroup, PerAgentGroup
from ..simulation.logs import Recorder
from ..simulation.result import SimulationResult
from ..simulation.sampled import SampleExchange, Schedule, sample_loop
from ..simulation.team import Team
from .neighbours import Neighbours, sends_steering
from .zenoh_ import ZenohLink

Array = npt.NDArray[np.float64]

MODES = ("lockstep", "realtime")
"""How a distributed run is paced (module docstring)."""

RESEND = 0.05
"""Seconds a lockstep process waits before it sends its last two samples again."""

MATCH_WAIT = 10.0
"""Realtime: seconds a process waits for its readers' subscriptions before it reports ready."""

DEFAULT_TIMEOUT = 1.0
"""``network.timeout`` when the scenario has no ``network:`` section [s]."""


@dataclass
class Part:
    """What one process hands back: its agents' logs and what it saw of the network.

    Attributes:
        names: the agents it hosted.
        result: their logs (the avoidance log covers the pairs with a hosted agent).
        dropped: neighbours it found silent: ``{name: {"failed_at": t, "last_heard": t}}``
            [s, simulated time].
        latency: per sender and kind (``"a/z"``, ``"a/b"``), the latencies of the messages
            used [s] (realtime only).
        lost: per sender and kind, sequence numbers between the first and the
            newest received that never arrived (realtime only).
        first: per sender and kind, the sequence number of the first message
            received (those before it were sent before the subscription
            reached the sender).
        deadline_misses: control samples whose work ended after their deadline.
        steps: control samples run.
        mode: ``lockstep`` or ``realtime``.
        listened: per hosted agent, the senders its law reads.
        steering_age: realtime, per sender of b: for each control sample, how
            many samples old the b used was (sample minus the b's sequence
            number; -1: none had arrived yet, zero was used). Lockstep uses b
            of the same sample, always.
    """

    names: list[str]
    result: SimulationResult
    dropped: dict[str, dict[str, float]] = field(default_factory=dict)
    latency: dict[str, list[float]] = field(default_factory=dict)
    lost: dict[str, int] = field(default_factory=dict)
    first: dict[str, int] = field(default_factory=dict)
    deadline_misses: int = 0
    steps: int = 0
    mode: str = "lockstep"
    listened: dict[str, list[str]] = field(default_factory=dict)
    steering_age: dict[str, list[int]] = field(default_factory=dict)


def check_distributable(scenario: Any) -> None:
    """Refuse a scenario that cannot run as separate processes.

    Raises:
        ConfigurationError: naming ``control_rate`` (a continuous run) or an
            r_passive member's ``controller.type``.
    """
    if scenario.options.control_rate is None:
        raise ConfigurationError(
            "control_rate",
            "agents in separate processes exchange messages at control samples, "
            "but this scenario is continuous (control_rate: null)",
            "set control_rate, e.g. control_rate: 100",
        )
    damped = [
        (i, a.name)
        for i, a in enumerate(scenario.agents)
        if getattr(a.controller, "damper_coupling", False)
    ]
    if damped:
        raise ConfigurationError(
            f"agents[{damped[0][0]}].controller.type",
            f"agents {[name for _, name in damped]} run r_passive and exchange r = ż + λz, "
            "but the processes of nhpbc launch exchange z",
            "run the scenario with nhpbc run",
        )


def network_timeout(scenario: Any) -> float:
    """``network.timeout`` of the scenario [s], or :data:`DEFAULT_TIMEOUT`."""
    network = getattr(scenario.spec, "network", None)
    timeout = getattr(network, "timeout", None)
    return DEFAULT_TIMEOUT if timeout is None else float(timeout)


def _await_readers(team: Team, local: list[int], link: ZenohLink) -> None:
    """Wait until every key with a reader in another process is matched, at most MATCH_WAIT s.

    In realtime a message sent before its subscriber is known is lost for
    good (measured: the first 31 samples of a 100 Hz run, without this wait).
    """
    local_set = set(local)
    keys = []
    for i in local:
        agent = team.agents[i]
        if i in team.cooperative and set(agent.controller.neighbours) - {  # type: ignore[attr-defined]
            team.agents[j].name for j in local_set
        }:
            keys.append((agent.name, "z"))
            if sends_steering(team, i):
                keys.append((agent.name, "b"))
        if team.avoidance is not None and len(local_set) < len(team.agents):
            keys.append((agent.name, "pose"))
    deadline = time.monotonic() + MATCH_WAIT
    while keys and time.monotonic() < deadline:
        keys = [key for key in keys if not link.matched(*key)]
        if keys:
            time.sleep(0.01)


def _drop_edges(
    groups: list[Any], dead: int, names: list[str]
) -> dict[int, tuple[int, int, Array]]:
    """Take the dead agent's edges out of the hosted laws.

    Batched groups get zero weights on the dead neighbour (an exact zero in
    u_i); an agent stepped on its own gets, in its own copy of z, the value
    z_i - r_ji that makes that edge's error zero. Either way the edge also
    leaves the stiffness Σ W_ij + K_L that the wheeled law's steering term
    reads (``drop_source``). Returns the substitutions by group position:
    (dead row, own row, r_ji).
    """
    substitutions = {}
    for g, group in enumerate(groups):
        if isinstance(group, (FamilyGroup, PerAgentGroup)):
            group.drop_source(dead)
        if isinstance(group, PerAgentGroup) and group.cooperative:
            coupling = group.controller.coupling
            for name, _, offset in coupling.neighbours:
                if name == names[dead]:
                    substitutions[g] = (dead, int(group.members[0]), np.asarray(offset))
    return substitutions


class _ZenohExchange(SampleExchange):
    """The sample loop's trades with the other processes (module docstring).

    At each sample: publish the hosted agents' z (and pose), gather the
    neighbours' (lockstep: of the same sample; realtime: the newest), judge
    silence and drop who fell silent; then, for one-hop teams, the same for
    b. A lockstep process resends its last samples from a heartbeat thread.
    """

    def __init__(
        self,
        team: Team,
        groups: list[AgentGroup],
        local: list[int],
        link: ZenohLink,
        neighbours: Neighbours,
        lockstep: bool,
        period: float,
        t0: float,
        on_sample: Callable[[float], None] | None,
    ) -> None:
        self.team, self.groups, self.local, self.link = team, groups, local, link
        self.neighbours, self.lockstep, self.period, self.t0 = neighbours, lockstep, period, t0
        self.on_sample = on_sample
        self.names = [agent.name for agent in team.agents]
        self.where = {
            int(i): (g, j) for g, group in enumerate(groups) for j, i in enumerate(group.members)
        }
        self.senders = [i for i in local if sends_steering(team, i)]
        self.substitutions: dict[int, tuple[int, int, Array]] = {}
        self.dropped: dict[str, dict[str, float]] = {}
        self.sent: dict[tuple[str, str], list[bytes]] = {}
        self.sending = threading.Lock()  # the loop's publications and the heartbeat's resends
        self.stopped = threading.Event()
        self.misses = 0
        self.steering_age: dict[str, list[int]] = {}
        self.states: list[Any] = []
        if lockstep:
            threading.Thread(target=self._heartbeat, name="nhpbc-heartbeat", daemon=True).start()

    @property
    def remote(self) -> Mapping[int, tuple[Array, Array]] | None:  # type: ignore[override]
        return self.neighbours.pose if self.team.avoidance is not None else None

    # -- the loop's hooks ----------------------------------------------------------

    def begin(self, step: int, t: float) -> None:
        if not self.lockstep:
            delay = self.t0 + step * self.period - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def cooperative(
        self, step: int, t: float, states: list[Any], modes: list[Any], z: Array | None
    ) -> Array | None:
        self.states = states
        self._publish(step, t, z)
        self._gather(step, t, ("z", "pose"))
        if z is not None:
            for j, value in self.neighbours.z.items():
                z[j] = value
        return z

    def views(self, z: Array | None, count: int) -> list[Array | None]:
        views: list[Array | None] = [z] * count
        for g, (dead, own, offset) in self.substitutions.items():
            assert z is not None
            view = z.copy()
            view[dead] = z[own] - offset  # that edge's error is zero: dropped
            views[g] = view
        return views

    def steering(self, step: int, t: float, b: Array | None) -> Array | None:
        """Second exchange: the hosted members' b (after the guards), then the neighbours'."""
        if not self.team.sends_steering:
            return b
        if b is None:
            b = np.zeros((len(self.names), self.team.dim))
        self._publish(step, t, None, b)
        self._gather(step, t, ("b",))
        neighbours = self.neighbours
        for j, value in neighbours.b.items():
            b[j] = value
        if not self.lockstep:
            for j in neighbours.b_from:
                held = neighbours.inboxes["b"].newest.get(self.names[j])
                age = -1 if held is None else step - held.sequence
                self.steering_age.setdefault(self.names[j], []).append(age)
        return b

    def end(self, step: int, t: float, logged: bool) -> None:
        if logged and self.on_sample is not None:
            self.on_sample(t)
        final = step >= self.neighbours.last  # no next sample to be late for
        if not self.lockstep and not final:
            if time.monotonic() > self.t0 + (step + 1) * self.period:
                self.misses += 1

    def close(self) -> None:
        """Lockstep: send the last sample once more (a late neighbour may await it), then stop."""
        if self.lockstep:
            self._resend()
            time.sleep(RESEND)
            self.stopped.set()

    # -- messages ------------------------------------------------------------------

    def _publish(self, step: int, t: float, z: Array | None, b: Array | None = None) -> None:
        team, groups, states = self.team, self.groups, self.states
        stamp = t if self.lockstep else time.time()
        for i in self.local:
            g, j = self.where[i]
            kinds = []
            if b is not None:
                if i in self.senders:
                    kinds.append(("b", b[i]))
            else:
                if z is not None and i in team.cooperative:
                    kinds.append(("z", z[i]))
                if team.avoidance is not None:
                    qdot, _ = groups[g].velocities(states[g])
                    position = groups[g].positions(states[g])[j]
                    kinds.append(("pose", np.concatenate([position, qdot[j]])))
            for kind, values in kinds:
                payload = encode(Message(self.names[i], step, stamp, values))
                with self.sending:
                    self.link.publish(self.names[i], kind, payload)
                    if self.lockstep:
                        history = self.sent.setdefault((self.names[i], kind), [])
                        history.append(payload)
                        del history[:-2]

    def _resend(self) -> None:
        with self.sending:
            for (name, kind), history in self.sent.items():
                for payload in history:
                    self.link.publish(name, kind, payload)

    def _heartbeat(self) -> None:
        # Lockstep: the last two samples again every RESEND seconds, while
        # this process waits and while it computes (a first sample can take
        # longer than network.timeout on a loaded machine: 1.4 s of silence measured).
        while not self.stopped.wait(RESEND):
            try:
                self._resend()
            except Exception:  # noqa: BLE001 - the session closed under it: the run is over
                return

    def _drop_silent(self, t: float) -> None:
        neighbours = self.neighbours
        for j in neighbours.silent():
            neighbours.dropped[j] = t
            self.dropped[self.names[j]] = {
                "failed_at": t,
                "last_heard": neighbours.last_heard(j, self.period),  # type: ignore[dict-item]
            }
            if j in neighbours.pose:  # a robot that fell silent stays where it was, at rest
                q, qdot = neighbours.pose[j]
                neighbours.pose[j] = (q, np.zeros_like(qdot))
            if j in neighbours.b:  # its pull leaves the laws as its edges do
                neighbours.b[j] = np.zeros_like(neighbours.b[j])
            self.substitutions.update(_drop_edges(self.groups, j, self.names))

    def _drain(self) -> None:
        while True:
            try:
                self.neighbours.take(self.link.received.get_nowait(), self.lockstep)
            except queue.Empty:
                break

    def _gather(self, step: int, t: float, kinds: tuple[str, ...]) -> None:
        neighbours, received = self.neighbours, self.link.received
        if not self.lockstep:
            self._drain()
            self._drop_silent(t)
            return
        checked = time.monotonic()
        while neighbours.waiting_for(step, kinds):
            try:
                neighbours.take(received.get(timeout=RESEND / 2), self.lockstep)
            except queue.Empty:
                pass
            now = time.monotonic()
            if now - checked > RESEND:
                # Judge silence on everything that has arrived: after a stall
                # of this process, its queue holds the neighbours' resends.
                self._drain()
                self._drop_silent(t)
                checked = now
        neighbours.consume(step, kinds)


def run_agents(
    scenario: Any,
    names: list[str],
    link: ZenohLink,
    mode: str = "lockstep",
    start: float | None = None,
    on_sample: Callable[[float], None] | None = None,
    ready: Callable[[], float | None] | None = None,
) -> Part:
    """Run the agents ``names`` of ``scenario`` against their neighbours over ``link``.

    Args:
        scenario: the loaded scenario (every process loads the same file).
        names: the agents this process hosts.
        link: the open zenoh session.
        mode: ``lockstep`` or ``realtime`` (module docstring).
        start: realtime: wall-clock time (``time.time()``) of sample 0;
            None starts now.
        on_sample: called with the simulated time at each logged sample.
        ready: called once the subscriptions are declared (realtime: and the
            neighbours' subscriptions have reached this process's publishers,
            or :data:`MATCH_WAIT` has passed); it may return the start time,
            which then replaces ``start`` (a launcher's common start).

    Returns:
        The :class:`Part` of this process.
    """
    check_distributable(scenario)
    if mode not in MODES:
        raise ConfigurationError("--mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    options = scenario.options
    schedule = Schedule.of(options, len(scenario.agents))
    team = Team(scenario.agents, options, scenario.avoidance, None)
    unknown = [name for name in names if name not in team.index]
    if unknown:
        raise ConfigurationError(
            "--name", f"no agent {unknown[0]!r} in the scenario; agents: {', '.join(team.index)}"
        )
    local = sorted(team.index[name] for name in names)
    if team.avoidance is not None:
        team.avoidance.focus_on(local)  # the other pairs are their own processes' business
    groups = team.build_groups(options.batch, only=set(local))
    neighbours = Neighbours(team, local, link, network_timeout(scenario), schedule.steps)
    lockstep = mode == "lockstep"
    if not lockstep:
        _await_readers(team, local, link)
    if ready is not None:
        start = ready()
    recorder = Recorder(team, groups, schedule.rows)
    wall_start = time.perf_counter()
    if lockstep or start is None:
        t0 = time.monotonic()
    else:
        t0 = time.monotonic() + (start - time.time())
    exchange = _ZenohExchange(
        team, groups, local, link, neighbours, lockstep, schedule.period, t0, on_sample
    )
    try:
        end = sample_loop(team, groups, schedule, options.substeps, recorder, exchange)
    finally:
        exchange.close()
    result = recorder.result(end.events)
    result.wall_time = time.perf_counter() - wall_start
    result.failure = end.failure
    result.failed_at = end.failed_at
    result.mode = "sampled"
    result.rhs_evaluations = team.evaluations
    # Lost: gaps between the first and the newest message received; before
    # the first: sent while the subscription was still on its way.
    lost = {
        name: newest + 1 - neighbours.first_sequence[name] - neighbours.count[name]
        for name, newest in neighbours.newest_sequence.items()
    }
    return Part(
        names=[team.agents[i].name for i in local],
        result=result,
        dropped=exchange.dropped,
        latency={k: v for k, v in neighbours.latency.items() if v},
        lost=lost,
        first=dict(neighbours.first_sequence),
        deadline_misses=exchange.misses,
        steps=end.step + 1,
        mode=mode,
        listened=neighbours.listened,
        steering_age=exchange.steering_age,
    )
