"""Agents as separate processes over zenoh (``nhpbc launch``, ``nhpbc agent``).

- :mod:`~nhpbc.distributed.zenoh_`: sessions, key expressions, payloads;
- :mod:`~nhpbc.distributed.agent_loop`: one process's closed loop over its
  own agents, in lockstep or in real time, and its fault rule;
- :mod:`~nhpbc.distributed.process`: the ``nhpbc agent`` command;
- :mod:`~nhpbc.distributed.launch`: the ``nhpbc launch`` command's processes;
- :mod:`~nhpbc.distributed.merge`: one result from the processes' parts.

The wire format is documented in docs/distributed.md.
"""

from .agent_loop import MODES, Part, run_agents
from .zenoh_ import key_expression

__all__ = ["MODES", "Part", "key_expression", "run_agents"]
