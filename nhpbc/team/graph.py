r"""Communication graphs and the distributed consensus input (THEORY §8).

An undirected edge (tail, head) with weight W ≻ 0 and offset r asks for
z_head - z_tail = r. Leaders pull their own z towards a target. The team
coupling potential is

.. math::

    V_c = \tfrac12 \sum_{edges} (z_h - z_t - r)^T W (z_h - z_t - r)
        + \tfrac12 \sum_{leaders} (z_i - z_i^*)^T K_L (z_i - z_i^*),

and agent i's distributed input is u_i = -∂V_c/∂z_i
= Σ_{j ∈ N_i} W_ij (z_j - z_i + r_ji) + K_L (z*_i - z_i), which needs only
the neighbours' z: :class:`LocalCoupling` is that local view, and it refuses
anything but its neighbours.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import as_matrix, as_vector, check_positive_definite
from ..exceptions import ConfigurationError, NotFound

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Edge:
    """z_head - z_tail → offset, with weight W [ℓ, ℓ]."""

    tail: str
    head: str
    weight: Array
    offset: Array

    @property
    def key(self) -> str:
        """``tail--head``, the edge's name in summaries."""
        return f"{self.tail}--{self.head}"


@dataclass(frozen=True)
class Leader:
    """An agent pulled towards a target z* with gain K_L [ℓ, ℓ]."""

    agent: str
    gain: Array
    target: Array


@dataclass(frozen=True)
class LocalCoupling:
    """What agent ``agent`` knows of the graph: its incident edges and leader term.

    Attributes:
        agent: the agent.
        neighbours: (neighbour, W, r_ji) with u_i = Σ W (z_j - z_i + r_ji).
        leader: the agent's leader term, if any.
    """

    agent: str
    neighbours: tuple[tuple[str, Array, Array], ...]
    leader: Leader | None

    @property
    def neighbour_names(self) -> tuple[str, ...]:
        """Names of the neighbours."""
        return tuple(name for name, _, _ in self.neighbours)

    @classmethod
    def __batch__(cls, members: list[LocalCoupling]) -> tuple[LocalCoupling, ...]:
        """A batch of agents keeps each member's own coupling.

        The simulator's groups build their edge arrays from them
        (:class:`~nhpbc.simulation.groups.NetworkArrays`).
        """
        return tuple(members)

    def __batch_signature__(self) -> tuple[str, ...]:
        """Any two couplings batch together: their edges are data, not structure."""
        return ("local_coupling",)

    def compute_input(self, z_own: Array, neighbour_z: Mapping[str, Array]) -> Array:
        """u_i from the agent's own z and its neighbours' z only.

        Raises:
            KeyError: a neighbour's z is missing, or an agent that is not a
                neighbour is given (locality is enforced, not assumed).
        """
        extra = set(neighbour_z) - set(self.neighbour_names)
        if extra:
            raise KeyError(f"{self.agent} was given z of non-neighbours {sorted(extra)}")
        u = np.zeros_like(z_own)
        for name, weight, offset in self.neighbours:
            u = u + weight @ (neighbour_z[name] - z_own + offset)
        if self.leader is not None:
            u = u + self.leader.gain @ (self.leader.target - z_own)
        return u

    def compute_pull(self, neighbour_steering: Mapping[str, Array]) -> Array:
        """Σ_{j ∈ N_i} W_ij b_j: the neighbours' steering vectors as a network input [ℓ].

        b_j = Ψ_s,jᵀ a_j is what a wheeled neighbour sends with its z (zero
        for the others, which may be left out); it is -∂V_dr,j/∂z_i mapped
        back through W (docs/theory.md §9.6).

        Raises:
            KeyError: an agent that is not a neighbour is given.
        """
        extra = set(neighbour_steering) - set(self.neighbour_names)
        if extra:
            raise KeyError(f"{self.agent} was given messages of non-neighbours {sorted(extra)}")
        pull: Array | None = None
        for name, weight, _ in self.neighbours:
            if name in neighbour_steering:
                term = weight @ np.asarray(neighbour_steering[name], dtype=float)
                pull = term if pull is None else pull + term
        if pull is None:
            return np.zeros(self.stiffness().shape[0])
        return pull

    def stiffness(self) -> Array:
        """-∂u_i/∂z_i = Σ W_ij + K_L (the Hessian of V_c in z_i)."""
        dim = self.neighbours[0][1].shape[0] if self.neighbours else self.leader.gain.shape[0]  # type: ignore[union-attr]
        total = np.zeros((dim, dim))
        for _, weight, _ in self.neighbours:
            total = total + weight
        if self.leader is not None:
            total = total + self.leader.gain
        return total


class CommunicationGraph:
    """Undirected weighted graph with offsets and leaders over named agents."""

    def __init__(
        self,
        agents: Sequence[str],
        dim: int,
        edges: Sequence[Edge],
        leaders: Sequence[Leader] = (),
        field: str = "graph",
        require_connected: bool = True,
    ) -> None:
        """Build and validate the graph.

        Raises:
            NotFound: an edge or leader names an unknown agent.
            ConfigurationError: a self-loop, a repeated edge, a weight that is
                not positive definite, a wrong size, or a disconnected graph
                when ``require_connected`` (consensus between separate parts is
                impossible, so a scenario that asks for one team is refused
                rather than warned about; teams of separate groups, such as
                pairs, set ``require_connected=False``).
        """
        self.agents = list(agents)
        self.dim = dim
        known = set(self.agents)
        seen: set[frozenset[str]] = set()
        checked = []
        for i, edge in enumerate(edges):
            where = f"{field}.edges[{i}]"
            for end in (edge.tail, edge.head):
                if end not in known:
                    raise NotFound(where, "agent", end, self.agents)
            if edge.tail == edge.head:
                raise ConfigurationError(where, f"edge from '{edge.tail}' to itself")
            pair = frozenset((edge.tail, edge.head))
            if pair in seen:
                raise ConfigurationError(where, f"repeated edge {edge.tail}--{edge.head}")
            seen.add(pair)
            weight = check_positive_definite(
                as_matrix(edge.weight, dim, f"{where}.weight"), f"{where}.weight"
            )
            offset = as_vector(edge.offset, dim, f"{where}.offset")
            checked.append(Edge(edge.tail, edge.head, weight, offset))
        self.edges = checked
        self.leaders = []
        for i, leader in enumerate(leaders):
            where = f"{field}.leaders[{i}]"
            if leader.agent not in known:
                raise NotFound(where, "agent", leader.agent, self.agents)
            gain = check_positive_definite(
                as_matrix(leader.gain, dim, f"{where}.gain"), f"{where}.gain"
            )
            target = as_vector(leader.target, dim, f"{where}.target")
            self.leaders.append(Leader(leader.agent, gain, target))
        self._incident: dict[str, list[tuple[str, Array, Array]]] | None = None
        self._leader_of: dict[str, Leader] = {}
        components = self.components()
        if require_connected and len(components) > 1:
            listed = "; ".join("{" + ", ".join(c) + "}" for c in components)
            raise ConfigurationError(
                f"{field}.edges",
                f"the graph is disconnected ({listed}): its parts cannot reach consensus",
                "add edges that join the parts, or set require_connected: false if the parts "
                "are meant to agree separately",
            )

    def components(self) -> list[list[str]]:
        """Connected components (lists of agent names)."""
        adjacency: dict[str, set[str]] = {name: set() for name in self.agents}
        for edge in self.edges:
            adjacency[edge.tail].add(edge.head)
            adjacency[edge.head].add(edge.tail)
        left, parts = set(self.agents), []
        for start in self.agents:
            if start not in left:
                continue
            stack, part = [start], []
            left.discard(start)
            while stack:
                node = stack.pop()
                part.append(node)
                for other in adjacency[node]:
                    if other in left:
                        left.discard(other)
                        stack.append(other)
            parts.append(sorted(part))
        return parts

    def local_coupling(self, agent: str) -> LocalCoupling:
        """The local view of ``agent`` (its edges and its leader term)."""
        if self._incident is None:
            # Every agent's edges in one pass (not one pass per agent).
            self._incident = {name: [] for name in self.agents}
            for edge in self.edges:
                self._incident[edge.tail].append((edge.head, edge.weight, -edge.offset))
                self._incident[edge.head].append((edge.tail, edge.weight, edge.offset.copy()))
            self._leader_of = {}
            for ld in self.leaders:
                self._leader_of.setdefault(ld.agent, ld)
        terms = tuple((other, w, r.copy()) for other, w, r in self._incident[agent])
        return LocalCoupling(agent, terms, self._leader_of.get(agent))

    def potential(self, z: Mapping[str, Array]) -> float:
        """V_c of the module docstring."""
        value = 0.0
        for edge in self.edges:
            e = z[edge.head] - z[edge.tail] - edge.offset
            value += 0.5 * float(e @ edge.weight @ e)
        for leader in self.leaders:
            e = z[leader.agent] - leader.target
            value += 0.5 * float(e @ leader.gain @ e)
        return value

    def edge_errors(self, z: Mapping[str, Array]) -> dict[str, float]:
        """‖z_h - z_t - r‖ per edge, keyed ``tail--head``."""
        return {
            edge.key: float(np.linalg.norm(z[edge.head] - z[edge.tail] - edge.offset))
            for edge in self.edges
        }


def topology_edges(
    kind: str, agents: Sequence[str], field: str = "graph.topology"
) -> list[tuple[str, str]]:
    """(tail, head) pairs of a named topology over ``agents`` in order.

    ``line``: a₀–a₁–…; ``ring``: a line closed back to a₀; ``complete``:
    every pair; ``pairs``: a₀–a₁, a₂–a₃, … (an even number of agents).
    """
    names = list(agents)
    if kind == "line":
        return [(names[i], names[i + 1]) for i in range(len(names) - 1)]
    if kind == "ring":
        if len(names) < 3:
            raise ConfigurationError(field, "a ring needs at least 3 agents")
        return [(names[i], names[(i + 1) % len(names)]) for i in range(len(names))]
    if kind == "complete":
        return [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    if kind == "pairs":
        if len(names) % 2:
            raise ConfigurationError(field, "pairs needs an even number of agents")
        return [(names[i], names[i + 1]) for i in range(0, len(names), 2)]
    raise NotFound(field, "topology", kind, ["line", "ring", "complete", "pairs"])
