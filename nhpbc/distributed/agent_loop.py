"""One process of a distributed run: its agents' plants and laws, fed over zenoh.

The loop is the sampled closed loop of :mod:`nhpbc.simulation.sampled`,
restricted to the agents this process hosts: the same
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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..exceptions import ConfigurationError
from ..network.inbox import Inbox, Message, decode, encode
from ..simulation.groups import FamilyGroup, PerAgentGroup
from ..simulation.logs import Recorder
from ..simulation.options import log_rate_of
from ..simulation.result import SimulationResult, SwitchEvent
from ..simulation.team import Team
from .zenoh_ import ZenohLink

Array = npt.NDArray[np.float64]

MODES = ("lockstep", "realtime")
"""How a distributed run is paced (module docstring)."""

RESEND = 0.05
"""Seconds a lockstep process waits before it sends its last two samples again."""

STARTUP_GRACE = 20.0
"""Seconds a neighbour may take to send its first message before it counts as silent."""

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


def sends_steering(team: Team, i: int) -> bool:
    """Agent ``i`` sends a steering vector b each sample (wheeled, one-hop law)."""
    controller = team.agents[i].controller
    return (
        i in team.cooperative
        and bool(getattr(controller, "one_hop", False))
        and hasattr(controller, "compute_team_steering")
    )


def network_timeout(scenario: Any) -> float:
    """``network.timeout`` of the scenario [s], or :data:`DEFAULT_TIMEOUT`."""
    network = getattr(scenario.spec, "network", None)
    timeout = getattr(network, "timeout", None)
    return DEFAULT_TIMEOUT if timeout is None else float(timeout)


class _Neighbours:
    """The senders one process listens to, their messages, and who fell silent."""

    def __init__(
        self, team: Team, local: list[int], link: ZenohLink, timeout: float, last: int
    ) -> None:
        agents = team.agents
        self.last = last  # the last sample: a sender that sent it has finished, not failed
        local_set = set(local)
        z_from: set[int] = set()
        self.listened: dict[str, list[str]] = {}
        for i in local:
            if i in team.cooperative:
                names = list(agents[i].controller.neighbours)  # type: ignore[attr-defined]
                self.listened[agents[i].name] = names
                z_from.update(team.index[name] for name in names)
        z_from -= local_set
        pose_from = set(range(len(agents))) - local_set if team.avoidance is not None else set()
        self.z_from, self.pose_from = sorted(z_from), sorted(pose_from)
        # Every team law adds its neighbours' pull Σ W_ij b_j: b of each remote sender.
        self.b_from = [j for j in self.z_from if sends_steering(team, j)]
        self.names = [agent.name for agent in agents]
        self.keys = (
            [(j, "z") for j in self.z_from]
            + [(j, "b") for j in self.b_from]
            + [(j, "pose") for j in self.pose_from]
        )
        self.inboxes = {
            "z": Inbox([self.names[j] for j in self.z_from], timeout),
            "b": Inbox([self.names[j] for j in self.b_from], timeout),
            "pose": Inbox([self.names[j] for j in self.pose_from], timeout),
        }
        self.timeout = timeout
        self.link = link
        for j, kind in self.keys:
            link.subscribe(self.names[j], kind)
        self.dim = team.dim
        self.sizes = [agent.model.n for agent in agents]
        # Values held per sender: the initial ones until a message comes.
        self.z: dict[int, Array] = {}
        self.pose: dict[int, tuple[Array, Array]] = {}
        self.b: dict[int, Array] = {j: np.zeros(team.dim) for j in self.b_from}
        for j in self.z_from:
            agent = agents[j]
            self.z[j] = np.asarray(agent.controller.compute_cooperative_variable(agent.q0))  # type: ignore[attr-defined]
        for j in self.pose_from:
            agent = agents[j]
            qdot = agent.model.velocity_basis(agent.q0) @ agent.nu0
            self.pose[j] = (np.asarray(agent.q0, dtype=float), np.asarray(qdot, dtype=float))
        self.pending: dict[tuple[int, str], dict[int, Message]] = {key: {} for key in self.keys}
        self.index = {name: j for j, name in enumerate(self.names)}
        self.start = time.monotonic()
        self.heard: dict[tuple[int, str], float | None] = {key: None for key in self.keys}
        self.dropped: dict[int, float] = {}
        self.latency: dict[str, list[float]] = {f"{self.names[j]}/{k}": [] for j, k in self.keys}
        self.newest_sequence: dict[str, int] = {}
        self.first_sequence: dict[str, int] = {}
        self.count: dict[str, int] = {}

    def now(self) -> float:
        return time.monotonic() - self.start

    def take(self, item: Any, lockstep: bool) -> None:
        """File one received payload: into the lockstep buffer or the inbox."""
        j = self.index[item.agent]
        if j in self.dropped:
            return
        try:
            message = decode(item.agent, item.payload)
        except ValueError:
            return  # not an nhpbc message: ignored, like any stale one
        now = self.now()
        key = (j, item.kind)
        if self.inboxes[item.kind].offer(message, now) or lockstep:
            self.heard[key] = now  # lockstep: a resent sample shows the sender is alive
        if lockstep:
            self.pending[key][message.sequence] = message
            return
        name = f"{item.agent}/{item.kind}"
        self.latency[name].append(item.arrived - message.stamp)
        self.count[name] = self.count.get(name, 0) + 1
        self.newest_sequence[name] = max(self.newest_sequence.get(name, -1), message.sequence)
        self.first_sequence.setdefault(name, message.sequence)
        self._hold(j, item.kind, message)

    def _hold(self, j: int, kind: str, message: Message) -> None:
        if kind == "z":
            self.z[j] = message.values[: self.dim]  # values after z: ignored
        elif kind == "b":
            self.b[j] = message.values[: self.dim]
        else:
            n = self.sizes[j]
            self.pose[j] = (message.values[:n], message.values[n : 2 * n])

    def silent(self) -> list[int]:
        """Senders that are silent now and not yet dropped (module docstring).

        One quiet key is enough: a neighbour that stops sending b is dropped
        as one that stops sending z.
        """
        now = self.now()
        grace = max(STARTUP_GRACE, self.timeout)
        found = []
        for j in sorted({j for j, _ in self.keys} - set(self.dropped)):
            if self.finished(j):
                continue
            for key in [key for key in self.keys if key[0] == j]:
                heard = self.heard[key]
                if (now > grace) if heard is None else (now - heard > self.timeout):
                    found.append(j)
                    break
        return found

    def finished(self, j: int) -> bool:
        """Sender ``j`` has sent its last sample on every key read here (not a failure)."""
        name = self.names[j]
        return all(
            self.inboxes[kind].newest.get(name) is not None
            and self.inboxes[kind].newest[name].sequence >= self.last  # type: ignore[union-attr]
            for jj, kind in self.keys
            if jj == j
        )

    def waiting_for(self, step: int, kinds: tuple[str, ...]) -> list[tuple[int, str]]:
        return [
            key
            for key in self.keys
            if key[1] in kinds and key[0] not in self.dropped and step not in self.pending[key]
        ]

    def consume(self, step: int, kinds: tuple[str, ...]) -> None:
        """Hold sample ``step`` of every sender's ``kinds`` (lockstep); forget older ones."""
        for key, buffer in self.pending.items():
            if key[1] not in kinds:
                continue
            message = buffer.pop(step, None)
            if message is not None and key[0] not in self.dropped:
                self._hold(key[0], key[1], message)
            for old in [s for s in buffer if s < step]:
                del buffer[old]

    def last_heard(self, j: int, period: float) -> float | None:
        sequences = [
            inbox.newest[self.names[j]].sequence  # type: ignore[union-attr]
            for inbox in self.inboxes.values()
            if self.names[j] in inbox.newest and inbox.newest[self.names[j]] is not None
        ]
        return max(sequences) * period if sequences else None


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
    period = 1.0 / options.control_rate
    steps = int(round(options.duration * options.control_rate))
    if abs(steps * period - options.duration) > 1e-9 * options.duration:
        raise ConfigurationError(
            "control_rate", "duration must be a whole number of control periods"
        )
    rate = log_rate_of(options, len(scenario.agents))
    log_every = max(1, int(round(options.control_rate / rate)))
    rows = len(range(0, steps + 1, log_every)) + (1 if steps % log_every else 0)
    h = period / options.substeps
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
    where = {int(i): (g, j) for g, group in enumerate(groups) for j, i in enumerate(group.members)}
    neighbours = _Neighbours(team, local, link, network_timeout(scenario), steps)
    lockstep = mode == "lockstep"
    if not lockstep:
        _await_readers(team, local, link)
    if ready is not None:
        start = ready()
    recorder = Recorder(team, groups, rows)
    x = team.initial_state()
    events: list[SwitchEvent] = []
    states = [group.evaluate(x) for group in groups]
    modes = [group.initial_modes(0.0, state) for group, state in zip(groups, states, strict=True)]
    segments = [np.zeros(len(group), dtype=np.int64) for group in groups]
    failure: str | None = None
    failed_at: float | None = None
    margin = team.avoidance.report_distance if team.avoidance is not None else 0.0
    substitutions: dict[int, tuple[int, int, Array]] = {}
    dropped: dict[str, dict[str, float]] = {}
    sent: dict[tuple[str, str], list[bytes]] = {}
    sending = threading.Lock()  # the loop's publications and the heartbeat's resends
    stopped = threading.Event()
    misses = 0
    steering_age: dict[str, list[int]] = {}
    wall_start = time.perf_counter()
    if lockstep or start is None:
        t0 = time.monotonic()
    else:
        t0 = time.monotonic() + (start - time.time())
    agent_names = [agent.name for agent in team.agents]
    # The one-hop law's second exchange: who sends b, and whether anybody does.
    steering = team.sends_steering
    senders = [i for i in local if sends_steering(team, i)]
    first_phase, second_phase = ("z", "pose"), ("b",)

    def publish(step: int, t: float, z: Array | None, b: Array | None = None) -> None:
        stamp = t if lockstep else time.time()
        for i in local:
            g, j = where[i]
            kinds = []
            if b is not None:
                if i in senders:
                    kinds.append(("b", b[i]))
            else:
                if z is not None and i in team.cooperative:
                    kinds.append(("z", z[i]))
                if team.avoidance is not None:
                    qdot, _ = groups[g].velocities(states[g])
                    position = groups[g].positions(states[g])[j]
                    kinds.append(("pose", np.concatenate([position, qdot[j]])))
            for kind, values in kinds:
                payload = encode(Message(agent_names[i], step, stamp, values))
                with sending:
                    link.publish(agent_names[i], kind, payload)
                    if lockstep:
                        history = sent.setdefault((agent_names[i], kind), [])
                        history.append(payload)
                        del history[:-2]

    def resend() -> None:
        with sending:
            for (name, kind), history in sent.items():
                for payload in history:
                    link.publish(name, kind, payload)

    def heartbeat() -> None:
        # Lockstep: the last two samples again every RESEND seconds, while
        # this process waits and while it computes (a first sample can take
        # longer than network.timeout on a loaded machine: 1.4 s of silence measured).
        while not stopped.wait(RESEND):
            try:
                resend()
            except Exception:  # noqa: BLE001 - the session closed under it: the run is over
                return

    def drop_silent(t: float) -> None:
        for j in neighbours.silent():
            neighbours.dropped[j] = t
            dropped[agent_names[j]] = {
                "failed_at": t,
                "last_heard": neighbours.last_heard(j, period),  # type: ignore[dict-item]
            }
            if j in neighbours.pose:  # a robot that fell silent stays where it was, at rest
                q, qdot = neighbours.pose[j]
                neighbours.pose[j] = (q, np.zeros_like(qdot))
            if j in neighbours.b:  # its pull leaves the laws as its edges do
                neighbours.b[j] = np.zeros_like(neighbours.b[j])
            substitutions.update(_drop_edges(groups, j, agent_names))

    def drain() -> None:
        while True:
            try:
                neighbours.take(link.received.get_nowait(), lockstep)
            except queue.Empty:
                break

    def gather(step: int, t: float, kinds: tuple[str, ...]) -> None:
        if not lockstep:
            drain()
            drop_silent(t)
            return
        checked = time.monotonic()
        while neighbours.waiting_for(step, kinds):
            try:
                neighbours.take(link.received.get(timeout=RESEND / 2), lockstep)
            except queue.Empty:
                pass
            now = time.monotonic()
            if now - checked > RESEND:
                # Judge silence on everything that has arrived: after a stall
                # of this process, its queue holds the neighbours' resends.
                drain()
                drop_silent(t)
                checked = now
        neighbours.consume(step, kinds)

    if lockstep:
        threading.Thread(target=heartbeat, name="nhpbc-heartbeat", daemon=True).start()
    for step in range(steps + 1):
        t = step * period
        if not lockstep:
            delay = t0 + step * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        if step:
            states = [group.evaluate(x) for group in groups]
        bad = team.first_diverged(groups, states)
        if bad is not None:
            failure, failed_at = f"{agent_names[bad]}: state became non-finite or unbounded", t
            break
        z = team.cooperative_array(groups, states)
        publish(step, t, z)
        gather(step, t, first_phase)
        if z is not None:
            for j, value in neighbours.z.items():
                z[j] = value
        logged = step % log_every == 0 or step == steps
        remote = neighbours.pose if team.avoidance is not None else None
        team.sense_groups(groups, states, t, margin if logged else 0.0, remote=remote)
        views = [z] * len(groups)
        for g, (dead, own, offset) in substitutions.items():
            assert z is not None
            view = z.copy()
            view[dead] = z[own] - offset  # that edge's error is zero: dropped
            views[g] = view
        for g, (group, state) in enumerate(zip(groups, states, strict=True)):
            modes[g], made = group.settle(t, state, modes[g], views[g])
            for j, guard, before, after in made:
                segments[g][j] += 1
                events.append(SwitchEvent(float(t), group.agents[j].name, guard, before, after))
        b: Array | None = None
        if steering:
            # Second exchange: the hosted members' b from the team's z as held
            # here (after the guards, as in the sampled loop), then the neighbours'.
            b = np.zeros((len(agent_names), team.dim))
            for g, (group, state) in enumerate(zip(groups, states, strict=True)):
                steered = group.steering(state, modes[g], views[g])
                if steered is not None:
                    b[group.members] = steered
            publish(step, t, z, b)
            gather(step, t, second_phase)
            for j, value in neighbours.b.items():
                b[j] = value
            if not lockstep:
                for j in neighbours.b_from:
                    held = neighbours.inboxes["b"].newest.get(agent_names[j])
                    age = -1 if held is None else step - held.sequence
                    steering_age.setdefault(agent_names[j], []).append(age)
        applied = [
            group.applied_inputs(state, modes[g], views[g], t, b)
            for g, (group, state) in enumerate(zip(groups, states, strict=True))
        ]
        taus = [a.tau for a in applied]
        if logged:
            recorder.record(t, states, taus, modes, segments, z, [a.bound for a in applied])
            if on_sample is not None:
                on_sample(t)
        if step == steps:
            break
        x = team.rk4(groups, x, states, taus, h, options.substeps)
        if not lockstep and time.monotonic() > t0 + (step + 1) * period:
            misses += 1
    if lockstep:
        # The last sample may still be awaited by a neighbour that joined late.
        resend()
        time.sleep(RESEND)
        stopped.set()
    result = recorder.result(events)
    result.wall_time = time.perf_counter() - wall_start
    result.failure = failure
    result.failed_at = failed_at
    result.mode = "sampled"
    result.rhs_evaluations = team.evaluations
    # Lost: gaps between the first and the newest message received; before
    # the first: sent while the subscription was still on its way.
    lost = {
        name: newest + 1 - neighbours.first_sequence[name] - neighbours.count[name]
        for name, newest in neighbours.newest_sequence.items()
    }
    return Part(
        names=[agent_names[i] for i in local],
        result=result,
        dropped=dropped,
        latency={k: v for k, v in neighbours.latency.items() if v},
        lost=lost,
        first=dict(neighbours.first_sequence),
        deadline_misses=misses,
        steps=step + 1,
        mode=mode,
        listened=neighbours.listened,
        steering_age=steering_age,
    )
