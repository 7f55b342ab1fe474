r"""A simulated network: delayed, lossy, failing links between team agents, over arrays.

Every undirected graph edge (tail, head) is two directed *links*,
tail → head and head → tail. A link carries the sender's message (its z,
then whatever else the team law sends) every ``1 / rate`` seconds; each
message gets its own delay and may be lost. What the receiver holds follows
:class:`~nhpbc.network.inbox.Inbox`: the newest message by sequence number
(stale and reordered ones are dropped), and a sender that has sent nothing
new for longer than ``timeout`` is silent, so the receiver drops the edge
until something new arrives. Before its first message a link is silent too.

The rule is applied over arrays of sequence numbers, all links at once, so
that a team of a hundred robots pays a few array operations per control
step rather than one Python object per message (the test suite checks it
against :class:`Inbox` message by message). Messages in flight sit in a
ring of ``K`` slots per link, slot = sequence mod K, with K larger than the
longest delay in send periods, so a slot is free when it is reused.

Delay models, per message: constant; ``uniform`` on [lo, hi] (independent
per message, so messages may be reordered); ``random_walk``
d ← clip(d + step·ξ, min, max) with ξ standard normal, once per message.
Loss models: Bernoulli with probability p per message, or Gilbert–Elliott
bursts: a link in the good state loses nothing and enters the bad state
with probability p_enter per message; in the bad state it loses every
message and leaves with probability p_leave (mean loss
p_enter / (p_enter + p_leave)). Failures: an agent whose radio fails at t
sends and receives nothing from t on; a failed edge loses every message sent
in [at, until). All random draws come from one seeded generator, in a fixed
order, so a run is reproducible from its seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

#: Arrival times within this many seconds of a control instant count as arrived
#: (a constant delay of k periods must arrive at the k-th sample, not the next).
ARRIVAL_SLACK = 1e-9

#: Sequence numbers of one run stay below 2**40 (10 years at 1 kHz), so
#: link·2**40 + sequence fits int64 for up to 8 million links.
_SPAN = 2**40


@dataclass(frozen=True)
class LinkSettings:
    """One directed link as the scenario resolved it.

    Attributes:
        sender: team index of the sending agent.
        receiver: team index of the receiving agent.
        edge: the graph edge's key ``tail--head``.
        direction: ``tail_to_head`` or ``head_to_tail``.
        send_every: send period in control steps (rate = control rate / send_every).
        delay: ``("constant", d)``, ``("uniform", lo, hi)`` or
            ``("random_walk", start, step, min, max)`` [s].
        loss: ``("bernoulli", p)`` or ``("burst", p_enter, p_leave)``.
        timeout: silence after which the receiver drops the edge [s].
        outages: [at, until) windows in which the link loses everything [s].
    """

    sender: int
    receiver: int
    edge: str
    direction: str
    send_every: int
    delay: tuple[object, ...] = ("constant", 0.0)
    loss: tuple[object, ...] = ("bernoulli", 0.0)
    timeout: float = float("inf")
    outages: tuple[tuple[float, float], ...] = ()

    @property
    def max_delay(self) -> float:
        """The longest delay the model can give [s]."""
        kind = self.delay[0]
        if kind == "constant":
            return float(self.delay[1])  # type: ignore[arg-type]
        if kind == "uniform":
            return float(self.delay[2])  # type: ignore[arg-type]
        return float(self.delay[4])  # type: ignore[arg-type]

    @property
    def constant_delay(self) -> bool:
        """The delay is the same for every message."""
        kind = self.delay[0]
        if kind == "constant":
            return True
        if kind == "uniform":
            return self.delay[1] == self.delay[2]
        return self.delay[2] == 0.0 or self.delay[3] == self.delay[4]

    @property
    def lossless(self) -> bool:
        """No message is ever lost (outages aside)."""
        return self.loss[0] == "bernoulli" and self.loss[1] == 0.0


@dataclass
class LinkCounts:
    """Per-link totals of a run (arrays over links)."""

    sent: npt.NDArray[np.int64]
    delivered: npt.NDArray[np.int64]  #: arrived at the receiver (accepted or stale)
    accepted: npt.NDArray[np.int64]  #: newer than what the receiver held
    stale: npt.NDArray[np.int64]  #: arrived, but older than what was held: dropped
    lost: npt.NDArray[np.int64]
    delay_sum: Array  #: Σ delay of the delivered ones [s]
    delay_max: Array  #: max delay of the delivered ones [s]

    @classmethod
    def zeros(cls, links: int) -> LinkCounts:
        """All zero."""
        ints = [np.zeros(links, dtype=np.int64) for _ in range(5)]
        return cls(*ints, np.zeros(links), np.zeros(links))


class SimulatedNetwork:
    """The links of a team, stepped with the control loop (module docstring).

    Each control step: :meth:`send` the agents' messages, then
    :meth:`deliver` what has arrived; the groups read :attr:`held` and
    :attr:`active` through their link tables (:meth:`link_table`).

    Args:
        links: the directed links.
        agents: the team's agent names (team indices).
        dim: ℓ, the size of z.
        width: number of values per message (z first).
        control_period: the control loop's period [s].
        seed: seed of the generator of every random draw.
        agent_failures: per agent name, when its radio fails [s].
    """

    def __init__(
        self,
        links: Sequence[LinkSettings],
        agents: Sequence[str],
        dim: int,
        width: int,
        control_period: float,
        seed: int = 0,
        agent_failures: dict[str, float] | None = None,
    ) -> None:
        self.dim = int(dim)
        self.links = list(links)
        self.agents = list(agents)
        self.width = int(width)
        self.period = float(control_period)
        self.seed = int(seed)
        self.agent_failures = dict(agent_failures or {})
        count = len(self.links)
        self.sender = np.array([lk.sender for lk in self.links], dtype=np.int64)
        self.receiver = np.array([lk.receiver for lk in self.links], dtype=np.int64)
        self.send_every = np.array([lk.send_every for lk in self.links], dtype=np.int64)
        self.timeout = np.array([lk.timeout for lk in self.links])
        self.index = {(lk.sender, lk.receiver): k for k, lk in enumerate(self.links)}
        fail = np.full(len(self.agents), np.inf)
        for name, at in self.agent_failures.items():
            fail[self.agents.index(name)] = at
        self.fail_time = fail
        # Delay parameters by model (unused entries stay 0).
        kinds = [lk.delay[0] for lk in self.links]
        self._constant = np.array([k == "constant" for k in kinds])
        self._uniform = np.array([k == "uniform" for k in kinds])
        self._walk = np.array([k == "random_walk" for k in kinds])
        self._d0 = np.array([float(lk.delay[1]) for lk in self.links])  # type: ignore[arg-type]
        self._hi = np.array(
            [
                float(lk.delay[2]) if k == "uniform" else 0.0
                for lk, k in zip(self.links, kinds, strict=True)
            ]  # type: ignore[arg-type]
        )
        walk = [
            lk.delay if k == "random_walk" else ("", 0.0, 0.0, 0.0, 0.0)
            for lk, k in zip(self.links, kinds, strict=True)
        ]
        self._step = np.array([float(w[2]) for w in walk])  # type: ignore[arg-type]
        self._lo = np.array([float(w[3]) for w in walk])  # type: ignore[arg-type]
        self._top = np.array([float(w[4]) for w in walk])  # type: ignore[arg-type]
        self.walk_delay = self._d0.copy()
        losses = [lk.loss for lk in self.links]
        self._burst = np.array([lo[0] == "burst" for lo in losses])
        self._p = np.array([float(lo[1]) if lo[0] == "bernoulli" else 0.0 for lo in losses])  # type: ignore[arg-type]
        self._enter = np.array([float(lo[1]) if lo[0] == "burst" else 0.0 for lo in losses])  # type: ignore[arg-type]
        self._leave = np.array([float(lo[2]) if lo[0] == "burst" else 1.0 for lo in losses])  # type: ignore[arg-type]
        self.bad = np.zeros(count, dtype=bool)
        widest = max((len(lk.outages) for lk in self.links), default=0)
        self._out_at = np.full((count, max(widest, 1)), np.inf)
        self._out_until = np.full((count, max(widest, 1)), np.inf)
        for k, lk in enumerate(self.links):
            for w, (at, until) in enumerate(lk.outages):
                self._out_at[k, w], self._out_until[k, w] = at, until
        # The in-flight ring: K slots per link.
        longest = max(
            (lk.max_delay / (lk.send_every * self.period) for lk in self.links), default=0.0
        )
        self.slots = int(np.ceil(longest + 1e-9)) + 2
        self.flight_seq = np.full((count, self.slots), -1, dtype=np.int64)
        self.flight_arrival = np.full((count, self.slots), np.inf)
        self.flight_stamp = np.zeros((count, self.slots))
        self.flight_values = np.zeros((count, self.slots, self.width))
        # What each receiver holds (Inbox.newest and Inbox.heard_at, per link).
        self.held = np.zeros((count, self.width))
        self.held_seq = np.full(count, -1, dtype=np.int64)
        self.held_stamp = np.full(count, np.nan)
        self.heard_at = np.zeros(count)
        self.active = np.zeros(count, dtype=bool)
        self.next_seq = np.zeros(count, dtype=np.int64)
        self.counts = LinkCounts.zeros(count)
        self.rng = np.random.default_rng(self.seed)
        #: Counts deliveries: readers cache what they gathered per version.
        self.version = 0
        self._always = np.ones(count, dtype=bool)
        self._never = np.zeros(count, dtype=bool)
        self._flags = {
            "every_step": bool(np.all(self.send_every == 1)),
            "failures": bool(np.any(np.isfinite(self.fail_time))),
            "uniform": bool(np.any(self._uniform)),
            "walk": bool(np.any(self._walk)),
            "bernoulli": bool(np.any(self._p > 0)),
            "burst": bool(np.any(self._burst)),
            "outages": bool(np.any(np.isfinite(self._out_at))),
        }

    # -- the step ------------------------------------------------------------

    def send(self, step: int, t: float, values: Array) -> None:
        """Send every link's message due at control step ``step`` (time t).

        Args:
            step: the control step.
            t: its time [s].
            values: every agent's outgoing values [N_agents, width].
        """
        flags = self._flags
        due = self._always if flags["every_step"] else (step % self.send_every) == 0
        if flags["failures"]:
            due = due & (self.fail_time[self.sender] > t + ARRIVAL_SLACK)
        count = len(self.links)
        # Each kind of draw is made for every link, due or not, when some link
        # uses it: a link's stream does not depend on when the others send.
        delay = self._d0
        if flags["uniform"]:
            delay = np.where(
                self._uniform, self._d0 + (self._hi - self._d0) * self.rng.random(count), delay
            )
        if flags["walk"]:
            walked = np.clip(
                self.walk_delay + self._step * self.rng.standard_normal(count), self._lo, self._top
            )
            self.walk_delay = np.where(self._walk & due, walked, self.walk_delay)
            delay = np.where(self._walk, self.walk_delay, delay)
        lost = self._never
        if flags["bernoulli"]:
            lost = self.rng.random(count) < self._p
        if flags["burst"]:
            # Gilbert–Elliott: the state moves once per message, then decides the loss.
            switch = self.rng.random(count)
            moved = np.where(self.bad, switch >= self._leave, switch < self._enter)
            self.bad = np.where(self._burst & due, moved, self.bad)
            lost = np.where(self._burst, self.bad, lost)
        if flags["outages"]:
            lost = lost | np.any(
                (self._out_at <= t + ARRIVAL_SLACK) & (t + ARRIVAL_SLACK < self._out_until), axis=1
            )
        if flags["failures"]:
            lost = lost | (self.fail_time[self.receiver] <= t + ARRIVAL_SLACK)
        seq = self.next_seq.copy()
        self.next_seq += due
        self.counts.sent += due
        self.counts.lost += due & lost
        keep = np.flatnonzero(due & ~lost)
        if keep.size:
            slot = seq[keep] % self.slots
            self.flight_seq[keep, slot] = seq[keep]
            self.flight_arrival[keep, slot] = t + delay[keep]
            self.flight_stamp[keep, slot] = t
            self.flight_values[keep, slot] = values[self.sender[keep]]

    def deliver(self, t: float) -> None:
        """Offer every message that has arrived by t to its receiver, in arrival order."""
        ready = self.flight_arrival <= t + ARRIVAL_SLACK  # [L, K]
        rows, slots = np.nonzero(ready)
        if rows.size:
            counts = self.counts
            arrived = np.bincount(rows, minlength=len(self.links))
            seq = self.flight_seq[rows, slots]
            delays = self.flight_arrival[rows, slots] - self.flight_stamp[rows, slots]
            counts.delivered += arrived
            counts.delay_sum += np.bincount(rows, weights=delays, minlength=len(self.links))
            np.maximum.at(counts.delay_max, rows, delays)
            # Inbox.offer one message at a time, in arrival order: a message is
            # accepted when its sequence beats the held one and every one that
            # arrived before it. Sorted by (link, arrival), a running maximum
            # of link·2⁴⁰ + sequence is a running maximum within each link.
            order = np.lexsort((self.flight_arrival[rows, slots], rows))
            r, c, q = rows[order], slots[order], seq[order]
            key = r * _SPAN + q
            before = np.empty_like(key)
            before[0] = -1
            np.maximum.accumulate(key[:-1], out=before[1:])
            first = np.ones(r.size, dtype=bool)
            first[1:] = r[1:] != r[:-1]
            prior = np.where(first, -1, before - r * _SPAN)
            won = q > np.maximum(self.held_seq[r], prior)
            accepted = np.bincount(r[won], minlength=len(self.links))
            # The newest accepted per link is the last one (sequences increase).
            last = won.copy()
            last[won] = np.append(r[won][1:] != r[won][:-1], True)
            take_rows, take_slots = r[last], c[last]
            counts.accepted += accepted
            counts.stale += arrived - accepted
            if take_rows.size:
                self.held_seq[take_rows] = self.flight_seq[take_rows, take_slots]
                self.held_stamp[take_rows] = self.flight_stamp[take_rows, take_slots]
                self.held[take_rows] = self.flight_values[take_rows, take_slots]
                self.heard_at[take_rows] = t
            self.flight_seq[rows, slots] = -1
            self.flight_arrival[rows, slots] = np.inf
        active = (self.held_seq >= 0) & (t - self.heard_at <= self.timeout)
        if self._flags["failures"]:
            active &= self.fail_time[self.receiver] > t + ARRIVAL_SLACK
        self.active = active
        self.version += 1

    # -- reading ---------------------------------------------------------------

    def link_table(
        self, receivers: Sequence[int], sources: npt.NDArray[np.int64]
    ) -> npt.NDArray[np.int64]:
        """Link index per (receiver row, neighbour slot) [N, D]; -1 where there is none.

        Args:
            receivers: the team index of each row's receiver.
            sources: the team index of each row's neighbour per slot [N, D].
        """
        table = np.full(sources.shape, -1, dtype=np.int64)
        for i, receiver in enumerate(receivers):
            for j, sender in enumerate(sources[i].tolist()):
                table[i, j] = self.index.get((int(sender), int(receiver)), -1)
        return table

    def stored_energy(self) -> float:
        """Energy stored in the channel [J]: zero for direct links (they carry no power)."""
        return 0.0

    def age(self, t: float) -> Array:
        """T minus the send time of the message each link holds [L] [s] (NaN before the first)."""
        return t - self.held_stamp


@dataclass
class NetworkLog:
    """What the network did over a run (one row per log sample).

    Attributes:
        links: the links, in the order of the arrays.
        seen: the z each receiver held, per link [T, L, ℓ] (NaN before the first message).
        active: the receiver used the link [T, L].
        age: t minus the send time of the held message [T, L] [s].
        lost: messages lost so far [T, L].
        sent: messages sent so far [T, L].
        counts: the run's totals per link.
        channel: ``direct`` or ``scattering`` per link.
        energy: energy stored in the channel [T] [J] (zeros for direct links).
        failed_at: per agent name, when its radio failed [s].
        guarantee: what passivity argument covers the run, in words.
    """

    links: list[LinkSettings]
    seen: Array
    active: npt.NDArray[np.bool_]
    age: Array
    lost: npt.NDArray[np.int64]
    sent: npt.NDArray[np.int64]
    counts: LinkCounts
    channel: list[str] = field(default_factory=list)
    energy: Array | None = None
    failed_at: dict[str, float] = field(default_factory=dict)
    guarantee: str = ""
