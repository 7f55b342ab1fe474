"""What one process of a distributed run holds of its neighbours (:mod:`.agent_loop`).

Per sender and kind (z, b, pose): the values its laws read (the initial
ones until a message comes), the lockstep buffer by sequence number, the
realtime inbox, when each key was last heard, and who was dropped as
silent (the rule is in :mod:`nhpbc.distributed.agent_loop`'s docstring).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import numpy.typing as npt

from ..network.inbox import Inbox, Message, decode
from ..simulation.team import Team
from .zenoh_ import ZenohLink

Array = npt.NDArray[np.float64]

#: Seconds a neighbour may take to send its first message before it counts as silent.
STARTUP_GRACE = 20.0


def sends_steering(team: Team, i: int) -> bool:
    """Agent ``i`` sends a steering vector b each sample (wheeled, one-hop law)."""
    controller = team.agents[i].controller
    return (
        i in team.cooperative
        and bool(getattr(controller, "one_hop", False))
        and hasattr(controller, "compute_team_steering")
    )


class Neighbours:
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
        """Seconds since this process started listening (monotonic clock)."""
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
        """Keys of ``kinds`` whose sample ``step`` has not come yet (lockstep; dropped: none)."""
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
        """Simulated time of the newest sample heard from sender ``j`` [s] (None: nothing)."""
        sequences = [
            inbox.newest[self.names[j]].sequence  # type: ignore[union-attr]
            for inbox in self.inboxes.values()
            if self.names[j] in inbox.newest and inbox.newest[self.names[j]] is not None
        ]
        return max(sequences) * period if sequences else None
