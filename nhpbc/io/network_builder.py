"""The ``network:`` section: links resolved edge by edge and direction by direction.

A link's settings are the section's, overridden by the edge's
``graph.edges[i].network``, overridden by its ``tail_to_head`` or
``head_to_tail``. Every value is checked here, naming the YAML field: a
negative delay or rate, a loss outside [0, 1), an impedance ≤ 0, a failure
naming an unknown agent or an edge not in the graph, ``scattering`` on an
agent without a passive (u, ż) port.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..exceptions import ConfigurationError, NotFound
from ..network.simulated import LinkSettings
from ..team.graph import CommunicationGraph
from .schema import AgentFailureSpec, EdgeFailureSpec, GraphSpec, NetworkSpec

_KEYS = ("rate", "delay", "loss", "impedance", "timeout")


@dataclass(frozen=True)
class NetworkPlan:
    """The built section: every link, its channel, and the run's failures.

    Attributes:
        links: the directed links (two per graph edge).
        channels: ``direct`` or ``scattering`` per link.
        impedance: wave impedance b per link (scattering links).
        agent_failures: per agent, when its radio fails [s].
        seed: seed of the network's random draws.
        guarantee: what passivity argument covers the run, in words.
        guaranteed: whether Σ H_d + V_c (+ the channel's energy) is meant to be
            non-increasing, so that ``team.lyapunov_max_increase`` is a check.
    """

    links: tuple[LinkSettings, ...]
    channels: tuple[str, ...]
    impedance: tuple[float, ...]
    agent_failures: dict[str, float]
    seed: int
    guarantee: str = ""
    guaranteed: bool = False


def _guarantee(
    links: list[LinkSettings], channels: list[str], wheeled: bool, failures: bool
) -> tuple[str, bool]:
    """The verdict of :class:`NetworkPlan` (docs/teams.md, networks)."""
    delayed = any(lk.max_delay > 0 for lk in links)
    lossy = any(not lk.lossless or lk.outages for lk in links)
    if failures:
        return "none: failures change the graph during the run", False
    if wheeled and (delayed or lossy):
        return "none: wheeled members with delay or loss have no passivity argument", False
    direct = [lk for lk, c in zip(links, channels, strict=True) if c == "direct"]
    if any(lk.max_delay > 0 for lk in direct):
        return "none: direct channel with delay (no passivity argument)", False
    if any(not lk.lossless for lk in direct):
        return "none: direct channel with loss (no passivity argument)", False
    if all(c == "direct" for c in channels):
        return "as without a network: no delay, no loss", True
    if all(lk.constant_delay and lk.lossless for lk in links):
        return (
            "passive: scattering channel with constant delays; Σ H_d + V_c plus the "
            "channel's stored energy is non-increasing",
            True,
        )
    return (
        "passive: scattering channel; wave-variable reconstruction never adds energy "
        "(varying delays or loss)",
        True,
    )


def _number(value: Any, field: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigurationError(field, f"expected a finite number, got {value!r}")
    if positive and not value > 0:
        raise ConfigurationError(field, f"must be positive, got {value}")
    if not positive and value < 0:
        raise ConfigurationError(field, f"must not be negative, got {value}")
    return float(value)


def _delay(value: Any, field: str) -> tuple[object, ...]:
    if not isinstance(value, dict):
        return ("constant", _number(value, field))
    if set(value) == {"uniform"}:
        bounds = value["uniform"]
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise ConfigurationError(f"{field}.uniform", "expected [lo, hi] in seconds")
        lo = _number(bounds[0], f"{field}.uniform[0]")
        hi = _number(bounds[1], f"{field}.uniform[1]")
        if hi < lo:
            raise ConfigurationError(f"{field}.uniform", f"hi {hi} is below lo {lo}")
        return ("uniform", lo, hi)
    if set(value) == {"random_walk"} and isinstance(value["random_walk"], dict):
        walk = value["random_walk"]
        keys = {"start", "step", "min", "max"}
        if set(walk) != keys:
            raise ConfigurationError(
                f"{field}.random_walk", f"expected the keys {sorted(keys)}, got {sorted(walk)}"
            )
        start, step = (_number(walk[k], f"{field}.random_walk.{k}") for k in ("start", "step"))
        low, high = (_number(walk[k], f"{field}.random_walk.{k}") for k in ("min", "max"))
        if not low <= start <= high:
            raise ConfigurationError(
                f"{field}.random_walk", f"need min ≤ start ≤ max, got {low}, {start}, {high}"
            )
        return ("random_walk", start, step, low, high)
    raise ConfigurationError(
        field, f"unknown delay {value!r}", "a number, {uniform: [lo, hi]} or {random_walk: ...}"
    )


def _loss(value: Any, field: str) -> tuple[object, ...]:
    if not isinstance(value, dict):
        p = _number(value, field)
        if not p < 1.0:
            raise ConfigurationError(field, f"a loss probability must be in [0, 1), got {p}")
        return ("bernoulli", p)
    if set(value) == {"burst"} and isinstance(value["burst"], dict):
        burst = value["burst"]
        if set(burst) != {"p_enter", "p_leave"}:
            raise ConfigurationError(f"{field}.burst", "expected the keys p_enter and p_leave")
        enter = _number(burst["p_enter"], f"{field}.burst.p_enter")
        leave = _number(burst["p_leave"], f"{field}.burst.p_leave", positive=True)
        if not enter < 1.0 or leave > 1.0:
            raise ConfigurationError(
                f"{field}.burst", "need 0 ≤ p_enter < 1 and 0 < p_leave ≤ 1 (a probability)"
            )
        return ("burst", enter, leave)
    raise ConfigurationError(field, f"unknown loss {value!r}", "a probability or {burst: ...}")


def has_passive_port(controller: Any) -> bool:
    """The team law exposes a passive (u, ż) port (holonomic and underactuated members)."""
    return hasattr(controller, "law") and hasattr(controller, "K_d")


def build_network(
    spec: NetworkSpec,
    graph_spec: GraphSpec | None,
    graph: CommunicationGraph | None,
    agents: list[Any],
    control_rate: float | None,
) -> NetworkPlan:
    """Resolve and check every link of the team's graph (module docstring).

    Raises:
        ConfigurationError: a bad value (naming its field), no graph, or a
            continuous run (the network is stepped with the control loop).
        NotFound: a failure names an unknown agent or an edge not in the graph.
    """
    if graph is None or graph_spec is None:
        raise ConfigurationError("network", "a network needs a team (a graph section)")
    if control_rate is None:
        raise ConfigurationError(
            "network",
            "the network is stepped with the control loop: it needs a sampled run",
            "set control_rate",
        )
    names = [agent.name for agent in agents]
    index = {name: i for i, name in enumerate(names)}
    overrides: dict[frozenset[str], tuple[Any, str]] = {}
    for i, edge_spec_i in enumerate(graph_spec.edges):
        if edge_spec_i.network is not None:
            overrides[frozenset((edge_spec_i.tail, edge_spec_i.head))] = (
                edge_spec_i.network,
                f"graph.edges[{i}].network",
            )
    # Failures.
    agent_failures: dict[str, float] = {}
    outages: dict[frozenset[str], list[tuple[float, float]]] = {}
    edges = {frozenset((e.tail, e.head)): e for e in graph.edges}
    for k, failure in enumerate(spec.failures):
        where = f"network.failures[{k}]"
        at = _number(failure.at, f"{where}.at")
        if isinstance(failure, AgentFailureSpec):
            if failure.agent not in graph.agents:
                raise NotFound(f"{where}.agent", "team agent", failure.agent, list(graph.agents))
            agent_failures[failure.agent] = min(at, agent_failures.get(failure.agent, math.inf))
        else:
            assert isinstance(failure, EdgeFailureSpec)
            pair = frozenset(failure.edge)
            if len(failure.edge) != 2 or pair not in edges:
                listed = [f"[{e.tail}, {e.head}]" for e in graph.edges]
                raise NotFound(f"{where}.edge", "edge", str(failure.edge), listed)
            until = math.inf if failure.until is None else _number(failure.until, f"{where}.until")
            if until <= at:
                raise ConfigurationError(f"{where}.until", f"must be after at ({at}), got {until}")
            outages.setdefault(pair, []).append((at, until))
    links: list[LinkSettings] = []
    channels: list[str] = []
    impedances: list[float] = []
    for edge in graph.edges:
        pair = frozenset((edge.tail, edge.head))
        edge_spec, edge_field = overrides.get(pair, (None, ""))
        channel = spec.channel
        if edge_spec is not None and edge_spec.channel is not None:
            channel = edge_spec.channel
        if channel == "scattering":
            for name in (edge.tail, edge.head):
                controller = agents[index[name]].controller
                if not has_passive_port(controller):
                    where = (
                        f"{edge_field}.channel"
                        if edge_spec is not None and edge_spec.channel
                        else "network.channel"
                    )
                    raise ConfigurationError(
                        where,
                        f"scattering needs a passive (u, ż) port, and agent '{name}' "
                        f"({type(controller).__name__}) has none: a wheeled member's network "
                        "input enters its potential, not a port",
                        "use channel: direct on its edges",
                    )
        for direction, (sender, receiver) in (
            ("tail_to_head", (edge.tail, edge.head)),
            ("head_to_tail", (edge.head, edge.tail)),
        ):
            values: dict[str, tuple[Any, str]] = {}
            for key in _KEYS:
                values[key] = (getattr(spec, key), f"network.{key}")
            layers = []
            if edge_spec is not None:
                layers.append((edge_spec, edge_field))
                one_way = getattr(edge_spec, direction)
                if one_way is not None:
                    layers.append((one_way, f"{edge_field}.{direction}"))
            for layer, where in layers:
                for key in _KEYS:
                    if getattr(layer, key) is not None:
                        values[key] = (getattr(layer, key), f"{where}.{key}")
            rate_value, rate_field = values["rate"]
            rate = (
                control_rate
                if rate_value is None
                else _number(rate_value, rate_field, positive=True)
            )
            ratio = control_rate / rate
            send_every = int(round(ratio))
            if send_every < 1 or abs(ratio - send_every) > 1e-9 * ratio:
                raise ConfigurationError(
                    rate_field,
                    f"{rate} Hz does not divide the control rate {control_rate} Hz",
                    "give control_rate / k for a whole number k ≥ 1",
                )
            delay = _delay(*values["delay"])
            loss = _loss(*values["loss"])
            impedance = _number(*values["impedance"], positive=True)
            timeout_value, timeout_field = values["timeout"]
            timeout = (
                math.inf
                if timeout_value is None
                else _number(timeout_value, timeout_field, positive=True)
            )
            links.append(
                LinkSettings(
                    sender=index[sender],
                    receiver=index[receiver],
                    edge=edge.key,
                    direction=direction,
                    send_every=send_every,
                    delay=delay,
                    loss=loss,
                    timeout=timeout,
                    outages=tuple(outages.get(pair, ())),
                )
            )
            channels.append(channel)
            impedances.append(impedance)
    wheeled = any(not has_passive_port(agents[index[name]].controller) for name in graph.agents)
    guarantee, guaranteed = _guarantee(
        links, channels, wheeled, bool(agent_failures) or bool(outages)
    )
    return NetworkPlan(
        tuple(links),
        tuple(channels),
        tuple(impedances),
        agent_failures,
        spec.seed,
        guarantee,
        guaranteed,
    )
