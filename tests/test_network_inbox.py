"""The shared message format and the receiver's newest-wins rule."""

import numpy as np
import pytest

from nhpbc.network import Inbox, Message, decode, encode


def test_wire_round_trip_is_little_endian_float64() -> None:
    message = Message("a", 7, 0.25, np.array([1.5, -2.0, 3.0]))
    raw = encode(message)
    assert len(raw) == 8 * 5
    words = np.frombuffer(raw, dtype="<f8")
    np.testing.assert_array_equal(words, [0.25, 7.0, 1.5, -2.0, 3.0])
    back = decode("a", raw, size=3)
    assert back.sequence == 7 and back.stamp == 0.25 and back.sender == "a"
    np.testing.assert_array_equal(back.values, message.values)


@pytest.mark.parametrize(
    "payload, size",
    [
        (b"\x00" * 12, None),
        (b"\x00" * 8, None),
        (np.array([0.0, 1.0, 2.0]).tobytes(), 2),
        (np.array([0.0, 1.5, 2.0]).tobytes(), None),
        (np.array([0.0, -1.0]).tobytes(), None),
    ],
)
def test_malformed_payloads_are_refused(payload: bytes, size: int | None) -> None:
    with pytest.raises(ValueError, match="message from 'b'"):
        decode("b", payload, size=size)


def test_stale_and_reordered_messages_are_dropped() -> None:
    inbox = Inbox(["a", "b"], timeout=0.5)
    assert inbox.values("a") is None
    assert inbox.offer(Message("a", 2, 0.2, np.array([2.0])), now=0.3)
    assert not inbox.offer(Message("a", 1, 0.1, np.array([1.0])), now=0.35)
    assert not inbox.offer(Message("a", 2, 0.2, np.array([9.0])), now=0.36)
    np.testing.assert_array_equal(inbox.values("a"), [2.0])
    assert inbox.delivered["a"] == 1 and inbox.stale["a"] == 2
    # b never spoke: silent once the timeout has passed since the start.
    assert inbox.silent(0.4) == ()
    assert inbox.silent(0.6) == ("b",)
    assert inbox.silent(0.81) == ("a", "b")
    with pytest.raises(KeyError):
        inbox.offer(Message("c", 0, 0.0, np.array([0.0])), now=0.0)
