"""What travels between agents: messages, their wire format, and the receiver's rule.

This package holds the pieces every transport shares, whether the messages
are delayed and dropped inside one simulation (the ``network:`` section) or
carried between processes by zenoh (``nhpbc launch``):

- :class:`~nhpbc.network.inbox.Message`, one sample of an agent's outgoing
  values with its sequence number and send time, and its little-endian
  float64 wire layout;
- :class:`~nhpbc.network.inbox.Inbox`, the receiver's rule: keep the newest
  message per sender by sequence number (stale and reordered ones are
  dropped), and call a sender silent once nothing new has come for longer
  than the timeout.
"""

from .inbox import Inbox, Message, decode, encode

__all__ = ["Inbox", "Message", "decode", "encode"]
