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

        def count() -> npt.NDArray[np.int64]:
            return np.zeros(links, dtype=np.int64)

        return cls(count(), count(), count(), count(), count(), np.zeros(links), np.zeros(links))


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
                float(lk.delay[2]) if k == "uniform" else 0.0  # type: ignore[arg-type]
                for lk, k in zip(self.links, kinds, strict=True)
            ]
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
        self.scattering: ScatteringChannel | None = None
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

    def send(
        self,
        step: int,
        t: float,
        values: Array,
        links: npt.NDArray[np.bool_] | None = None,
        per_link: bool = False,
    ) -> None:
        """Send every link's message due at control step ``step`` (time t).

        Args:
            step: the control step.
            t: its time [s].
            values: every agent's outgoing values [N_agents, width], or with
                ``per_link`` every link's [L, width].
            links: only these links send (default: all).
            per_link: ``values`` are per link (the scattering channel's waves).
        """
        flags = self._flags
        due = self._always if flags["every_step"] else (step % self.send_every) == 0
        if links is not None:
            due = due & links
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
            self.flight_values[keep, slot] = values[keep] if per_link else values[self.sender[keep]]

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
        if self.scattering is None:
            return 0.0
        return self.scattering.stored_energy(self)

    def attach_scattering(self, scattering: ScatteringChannel) -> None:
        """Make some links wave-variable links (:class:`ScatteringChannel`)."""
        self.scattering = scattering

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


class ScatteringChannel:
    r"""Wave variables on the (u, ż) port of every scattering edge (docs/theory.md §9.7).

    An edge (t, h) with weight W and offset r becomes two springs of
    stiffness 2W, one at each agent, between its z and a massless virtual
    end x, the two ends joined by a lossless transmission line of impedance
    b. End k (σ = +1 at the tail, -1 at the head) pushes into the line with
    f = σ 2W (z - x) at the flow φ = σ ẋ; it sends a = (f + b φ)/√(2b) and
    receives c, the wave the other end sent a delay ago. With the line's
    relation f - b φ = √(2b) c the end moves by

    .. math::  (b I + 2 W Δ) φ = σ 2W (z - x) - √(2b) c,  \qquad x ← x + Δ σ φ

    (implicit Euler over the control period Δ, so the spring never gains
    energy from the line), and the agent's network input is u = 2W (x - z).
    Power into the line at an end is fᵀφ = ½(|a|² - |c|²): the line stores
    the waves in flight, E = ½ Σ Δ |a|² ≥ 0, and with any constant delay the
    springs and the line together are passive. Without delay the line is a
    rigid rod: x_h = x_t + r, and the two springs in series are the edge's W.

    Reconstruction (after [deGroot2023], with wave integrals): a message
    carries the integral of the wave sent so far and the energy put in so
    far. The receiver lets out, each step, the part of the newest integral
    it holds that it has not let out yet, as far as the energy budget (put
    in minus let out) allows; the rest waits. A lost or overtaken message
    thus loses no wave (the next one carries it), so the line's length does
    not drift, and no energy is created. With a constant delay every step
    lets out exactly the wave sent a delay ago. The line's stored energy is
    Σ (put in - let out) ≥ 0.

    Attributes:
        mask: the scattering links [L].
        x: every link's receiving end [L, ℓ].
        out: energy let out per link [L] [J].
        sent: energy put in per link by its sender [L] [J].
    """

    def __init__(
        self,
        network: SimulatedNetwork,
        mask: npt.NDArray[np.bool_],
        impedance: Array,
        weight: Array,
        sign: Array,
        reverse: npt.NDArray[np.int64],
        x0: Array,
    ) -> None:
        """Build it.

        Args:
            network: the links.
            mask: which links are scattering links [L].
            impedance: b per link [L].
            weight: W of each link's edge [L, ℓ, ℓ].
            sign: σ of each link's receiving end [L].
            reverse: the index of the opposite link [L].
            x0: the receiving ends at t = 0 [L, ℓ].
        """
        count = len(network.links)
        self.mask = mask
        self.b = impedance
        self.W = weight
        self.sign = sign
        self.reverse = reverse
        self.x = x0.copy()
        self.out = np.zeros(count)
        self.sent = np.zeros(count)
        self.integral = np.zeros((count, network.dim))  # ∫ a dt sent per link
        self.used = np.zeros((count, network.dim))  # ∫ c dt let out per link
        self.period = network.period
        dim = network.dim
        eye = np.eye(dim)
        # (b I + 2 W Δ)⁻¹ per link, once.
        self._solve = np.linalg.inv(impedance[:, None, None] * eye + 2.0 * weight * self.period)
        self.force = np.zeros((count, dim))  # 2 (x - z) per link: u = 2W (x - z)

    def update(self, network: SimulatedNetwork, z_team: Array) -> Array:
        """One control step of every scattering end: returns the waves to send [L, width]."""
        dim, dt = network.dim, self.period
        z = z_team[network.receiver]
        # Messages carry the wave's integral: what has not been let out yet
        # comes out now, as far as the energy budget allows.
        heard = (network.held_seq >= 0) & self.mask
        owed = np.where(heard[:, None], network.held[:, :dim] - self.used, 0.0)
        c = owed / dt
        need = 0.5 * dt * np.sum(c * c, axis=1)
        put_in = np.where(network.held_seq >= 0, network.held[:, dim], 0.0)
        allow = np.maximum(put_in - self.out, 0.0)
        scale = np.where(need <= allow, 1.0, np.sqrt(allow / np.maximum(need, 1e-300)))
        c = c * scale[:, None]
        self.used = self.used + c * dt
        self.out += np.where(self.mask, 0.5 * dt * np.sum(c * c, axis=1), 0.0)
        sqrt2b = np.sqrt(2.0 * self.b)
        spring = np.einsum("lab,lb->la", self.W, z - self.x)  # W (z - x)
        rhs = 2.0 * self.sign[:, None] * spring - sqrt2b[:, None] * c
        phi = np.einsum("lab,lb->la", self._solve, rhs)
        x = self.x + dt * self.sign[:, None] * phi
        self.x = np.where(self.mask[:, None], x, self.x)
        f = 2.0 * self.sign[:, None] * np.einsum("lab,lb->la", self.W, z - self.x)
        a = (f + self.b[:, None] * phi) / sqrt2b[:, None]
        # 2 (x - z): the group multiplies by the edge's W (u = 2W (x - z)).
        self.force = np.where(self.mask[:, None], 2.0 * (self.x - z), 0.0)
        # Link k's receiving end sends on the opposite link.
        waves = np.zeros((len(network.links), network.width))
        outgoing = self.reverse
        # The sending side keeps the integral of its wave and the energy it
        # put in, whether or not a message goes out this step.
        energy = np.where(self.mask, 0.5 * dt * np.sum(a * a, axis=1), 0.0)
        self.integral[outgoing] += np.where(self.mask[:, None], a, 0.0) * dt
        self.sent[outgoing] += energy
        waves[:, :dim] = self.integral
        waves[:, dim] = self.sent
        network.version += 1  # the springs moved: readers gather again
        return waves

    def spring_energy(self, z_team: Array, network: SimulatedNetwork) -> float:
        """Σ ½ (z - x)ᵀ 2W (z - x) over the scattering ends [J]."""
        e = z_team[network.receiver] - self.x
        values = np.einsum("la,lab,lb->l", e, self.W, e)
        return float(np.sum(np.where(self.mask, values, 0.0)))

    def stored_energy(self, network: SimulatedNetwork) -> float:
        """Energy put into the scattering links and not yet let out [J] (≥ 0)."""
        return float(np.sum(np.where(self.mask, self.sent - self.out, 0.0)))
