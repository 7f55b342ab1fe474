"""Messages between agents and the receiver's newest-wins rule.

Wire layout of one message (all little-endian float64, so that a program in
any language can read it with one array view):

======  ===========================================================
index   value
======  ===========================================================
0       send time t [s] (simulated time in lockstep, wall clock otherwise)
1       sequence number, counting from 0 per sender (exact below 2**53)
2..     the values: z_i, then whatever else the team law sends
======  ===========================================================

The sender is not in the payload: a transport names it (a zenoh key
expression, an edge of the simulated network).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

HEADER = 2
"""Number of float64 words before the values: send time and sequence number."""

_MAX_SEQUENCE = 2**53


class Message(NamedTuple):
    """One sample an agent sends: ``values`` as they were at time ``stamp``."""

    sender: str
    sequence: int
    stamp: float
    values: Array


def encode(message: Message) -> bytes:
    """The wire bytes of ``message`` (see the module's table)."""
    if not 0 <= message.sequence < _MAX_SEQUENCE:
        raise ValueError(f"sequence {message.sequence} is outside [0, 2**53)")
    words = np.empty(HEADER + np.size(message.values), dtype="<f8")
    words[0] = message.stamp
    words[1] = message.sequence
    words[HEADER:] = np.ravel(message.values)
    return words.tobytes()


def decode(
    sender: str, payload: bytes | bytearray | memoryview, size: int | None = None
) -> Message:
    """The message in ``payload`` from ``sender``; ``size`` checks the number of values.

    Raises:
        ValueError: the payload is not a whole number of float64 words, is
            shorter than the header, has another number of values than
            ``size``, or carries a sequence number that is not a whole number
            in [0, 2**53).
    """
    raw = bytes(payload)
    if len(raw) % 8 or len(raw) < 8 * HEADER:
        raise ValueError(f"a message from {sender!r} has {len(raw)} bytes: expected 8·(2 + values)")
    words = np.frombuffer(raw, dtype="<f8")
    values = words[HEADER:].astype(np.float64)
    if size is not None and values.size != size:
        raise ValueError(f"a message from {sender!r} has {values.size} values: expected {size}")
    sequence = float(words[1])
    if not (0 <= sequence < _MAX_SEQUENCE and sequence == int(sequence)):
        raise ValueError(f"a message from {sender!r} has sequence number {sequence}")
    return Message(sender, int(sequence), float(words[0]), values)


class Inbox:
    """What one receiver holds: the newest message of each sender, by sequence number.

    A message older than (or equal to) the one held is stale and dropped, so
    reordering by the network never takes a receiver back in time. A sender
    from whom nothing new has arrived for longer than ``timeout`` is silent;
    the team law then drops that edge.

    Args:
        senders: The neighbours this receiver listens to.
        timeout: Seconds without a new message after which a sender is
            silent; ``inf`` never times out.
    """

    def __init__(self, senders: tuple[str, ...] | list[str], timeout: float = float("inf")) -> None:
        if not timeout > 0:
            raise ValueError(f"timeout must be positive, got {timeout}")
        self.timeout = float(timeout)
        self.newest: dict[str, Message | None] = {name: None for name in senders}
        self.heard_at: dict[str, float] = {name: 0.0 for name in senders}
        self.delivered = {name: 0 for name in senders}
        self.stale = {name: 0 for name in senders}

    def offer(self, message: Message, now: float) -> bool:
        """Take ``message`` received at ``now`` if it is newer than what is held."""
        if message.sender not in self.newest:
            raise KeyError(f"{message.sender!r} is not a sender of this inbox")
        held = self.newest[message.sender]
        if held is not None and message.sequence <= held.sequence:
            self.stale[message.sender] += 1
            return False
        self.newest[message.sender] = message
        self.heard_at[message.sender] = float(now)
        self.delivered[message.sender] += 1
        return True

    def values(self, sender: str) -> Array | None:
        """The newest values from ``sender``, or None before its first message."""
        held = self.newest[sender]
        return None if held is None else held.values

    def silent(self, now: float) -> tuple[str, ...]:
        """The senders from whom nothing new has come for longer than the timeout."""
        return tuple(name for name, heard in self.heard_at.items() if now - heard > self.timeout)
