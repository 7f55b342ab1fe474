"""The zenoh transport of a distributed run: sessions, key expressions, payloads.

One zenoh session per agent process. By default the processes are zenoh
peers on 127.0.0.1 with explicit endpoints: each listens on its own TCP port
and connects to the ports of the processes started before it, multicast
scouting off, so nothing else has to be installed or started. Given a
router's endpoint (``--connect tcp/HOST:PORT``) they are zenoh clients of
that router instead, for agents on several machines.

Key expressions (``<scenario>`` and ``<agent>`` as in the scenario file):

- ``nhpbc/<scenario>/<agent>/z``: the agent's cooperative variable z_i
  (ℓ values) at every control sample;
- ``nhpbc/<scenario>/<agent>/b``: its steering vector b_i (ℓ values), at
  every control sample after the z exchange of that sample, when the agent
  is a wheeled member under the one-hop law (docs/theory.md §9.6);
- ``nhpbc/<scenario>/<agent>/pose``: q_i then q̇_i, at every control sample,
  when the scenario has ``avoidance:`` (the neighbours sense the agent).

Payloads are the little-endian float64 words of
:mod:`nhpbc.network.inbox`: send time, sequence number (the control sample
index), values.
"""

from __future__ import annotations

import json
import queue
import re
import time
from collections.abc import Iterable
from typing import Any, NamedTuple

from ..exceptions import NhpbcError

KINDS = ("z", "b", "pose")
"""What an agent publishes: its cooperative variable, its steering vector (one-hop
wheeled members) and, with avoidance, its pose."""


def key_expression(scenario: str, agent: str, kind: str) -> str:
    """The zenoh key of ``agent``'s ``kind`` messages (``nhpbc/<scenario>/<agent>/<kind>``)."""
    return f"nhpbc/{scenario}/{agent}/{kind}"


class Received(NamedTuple):
    """One payload as it came off the wire: who, what, the bytes, and when [s, wall clock]."""

    agent: str
    kind: str
    payload: bytes
    arrived: float


class LinkError(NhpbcError):
    """A zenoh session could not be opened (an endpoint taken or malformed)."""


def _zenoh() -> Any:
    """The zenoh module, or an error that says how to install it."""
    try:
        import zenoh
    except ImportError as error:
        raise LinkError(
            f"agents as processes need eclipse-zenoh ({error}): "
            "pip install 'nhpbc[distributed]' (or pip install eclipse-zenoh)"
        ) from None
    return zenoh


def session_config(
    listen: Iterable[str] = (), connect: Iterable[str] = (), client: bool = False
) -> Any:
    """A ``zenoh.Config``: peer (or client) mode, explicit endpoints, no multicast scouting."""
    zenoh = _zenoh()
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("client" if client else "peer"))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


class ZenohLink:
    """One process's zenoh session: publishers for its agents, subscribers for the others.

    Everything received is put, with its arrival time, into :attr:`received`
    (a thread-safe queue read by the agent loop), so the zenoh callback
    threads never touch the simulation.

    Args:
        scenario: the scenario's name (first part of every key).
        listen: endpoints this process listens on (``tcp/127.0.0.1:7447``).
        connect: endpoints it connects to (other processes, or a router).
        client: be a zenoh client of a router instead of a peer.

    Raises:
        LinkError: the session cannot be opened (port taken, bad endpoint).
    """

    def __init__(
        self,
        scenario: str,
        listen: Iterable[str] = (),
        connect: Iterable[str] = (),
        client: bool = False,
    ) -> None:
        zenoh = _zenoh()
        self.scenario = scenario
        self.listen = list(listen)
        self.connect = list(connect)
        self.received: queue.SimpleQueue[Received] = queue.SimpleQueue()
        self._publishers: dict[tuple[str, str], Any] = {}
        self._subscribers: list[Any] = []
        try:
            self.session = zenoh.open(session_config(self.listen, self.connect, client))
        except Exception as error:  # zenoh raises its own ZError
            where = ", ".join(self.listen + self.connect) or "(no endpoint)"
            # zenoh's message names its Rust source files: keep the words only.
            reason = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(error))
            reason = reason.replace(": [", ": ").strip(" .[]")
            raise LinkError(
                f"cannot open a zenoh session on {where}: {reason}; choose a free port "
                "(nhpbc launch: leave --ports out) or check the endpoint (tcp/HOST:PORT)"
            ) from None

    def publish(self, agent: str, kind: str, payload: bytes) -> None:
        """Put ``payload`` on ``agent``'s ``kind`` key."""
        self.publisher(agent, kind).put(payload)

    def matched(self, agent: str, kind: str) -> bool:
        """A subscriber somewhere listens to ``agent``'s ``kind`` key (zenoh matching status)."""
        return bool(self.publisher(agent, kind).matching_status.matching)

    def publisher(self, agent: str, kind: str) -> Any:
        """The publisher of ``agent``'s ``kind`` key (declared on first use)."""
        publisher = self._publishers.get((agent, kind))
        if publisher is None:
            import zenoh

            key = key_expression(self.scenario, agent, kind)
            # Express: sent at once, not batched with later puts (a control
            # sample is one small message per key). Block: a message is not
            # dropped when the link's queue is full, it waits.
            publisher = self._publishers[(agent, kind)] = self.session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
        return publisher

    def subscribe(self, agent: str, kind: str) -> None:
        """Receive ``agent``'s ``kind`` messages into :attr:`received`."""
        received = self.received

        def on_sample(sample: Any) -> None:
            received.put(Received(agent, kind, sample.payload.to_bytes(), time.time()))

        key = key_expression(self.scenario, agent, kind)
        self._subscribers.append(self.session.declare_subscriber(key, on_sample))

    def close(self) -> None:
        """Undeclare everything and close the session."""
        try:
            self.session.close()
        except Exception:  # noqa: BLE001 - closing a session that is already gone
            pass
