"""The simulated network (nhpbc.network.simulated) and the ``network:`` section.

- the array rule equals :class:`~nhpbc.network.Inbox` message by message
  (held sequence, accepted, stale, heard_at, silence) under reordering and loss;
- zero delay and no loss reproduce the run without a network bit for bit;
- a constant delay d: the receiver holds the sender's z of t - d;
- loss statistics (Bernoulli, Gilbert–Elliott) and reproducibility from the seed;
- failures: a silent agent's neighbours drop its edge after the timeout,
  an edge outage is dropped and comes back;
- outputs: summary.json ``network``, ``failed_at``, trajectory.npz ``z_seen``.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from nhpbc.cli import main
from nhpbc.io import scenario_from_dict
from nhpbc.network import Inbox, Message
from nhpbc.network.simulated import LinkSettings, SimulatedNetwork
from nhpbc.simulation import simulate

TEAM = {
    "name": "network_team",
    "duration": 6.0,
    "control_rate": 100.0,
    "agents": [
        {
            "name": name,
            "model": {"type": "point_mass", "mass": 1.0, "dim": 1},
            "initial": {"q": [q]},
            "controller": {"type": "passive", "K_v": 2.0},
        }
        for name, q in (("a", 0.0), ("b", 2.0), ("c", -1.0))
    ],
    "graph": {
        "edges": [
            {"tail": "a", "head": "b", "weight": 2.0, "offset": 0.5},
            {"tail": "b", "head": "c", "weight": 2.0, "offset": 0.5},
        ],
        "leaders": [{"agent": "c", "gain": 3.0, "target": 1.0}],
    },
}


def _run(network=None, duration=None, edge=None):
    data = copy.deepcopy(TEAM)
    if network is not None:
        data["network"] = network
    if duration is not None:
        data["duration"] = duration
    if edge is not None:
        data["graph"]["edges"][0]["network"] = edge
    scenario = scenario_from_dict(data)
    return scenario, simulate(
        scenario.agents, scenario.options, graph=scenario.graph, network=scenario.network
    )


def test_array_rule_equals_the_inbox_message_by_message():
    """Random delays (reordering) and loss on 3 links: the arrays hold what Inbox holds."""
    links = [
        LinkSettings(
            0, 1, "a--b", "tail_to_head", 1, ("uniform", 0.0, 0.2), ("bernoulli", 0.2), 0.15
        ),
        LinkSettings(
            1,
            0,
            "a--b",
            "head_to_tail",
            2,
            ("random_walk", 0.1, 0.03, 0.0, 0.3),
            ("burst", 0.1, 0.3),
            0.15,
        ),
        LinkSettings(1, 2, "b--c", "tail_to_head", 1, ("constant", 0.05), ("bernoulli", 0.0), 0.15),
    ]
    period = 0.01
    network = SimulatedNetwork(links, ["a", "b", "c"], 1, 1, period, seed=7)
    inboxes = [Inbox(("s",), timeout=lk.timeout) for lk in links]
    rng = np.random.default_rng(1)
    checked_stale = 0
    for step in range(600):
        t = step * period
        network.send(step, t, rng.normal(size=(3, 1)))
        # The messages about to be delivered, in arrival order, offered to the Inbox.
        ready = network.flight_arrival <= t + 1e-9
        for k in range(len(links)):
            slots = np.flatnonzero(ready[k])
            for slot in slots[np.argsort(network.flight_arrival[k, slots], kind="stable")]:
                message = Message(
                    "s",
                    int(network.flight_seq[k, slot]),
                    float(network.flight_stamp[k, slot]),
                    network.flight_values[k, slot].copy(),
                )
                inboxes[k].offer(message, t)
        network.deliver(t)
        for k, inbox in enumerate(inboxes):
            held = inbox.newest["s"]
            assert network.held_seq[k] == (-1 if held is None else held.sequence)
            if held is not None:
                assert np.array_equal(network.held[k], held.values)
                assert network.heard_at[k] == inbox.heard_at["s"]
            assert network.counts.accepted[k] == inbox.delivered["s"]
            assert network.counts.stale[k] == inbox.stale["s"]
            silent = bool(inbox.silent(t)) or held is None
            assert network.active[k] == (not silent)
        checked_stale = int(network.counts.stale.sum())
    assert checked_stale > 50  # reordering happened, and was dropped by sequence number
    assert network.counts.lost[0] > 0 and network.counts.lost[1] > 0


def test_zero_delay_lossless_network_is_the_run_without_one():
    _, plain = _run()
    _, networked = _run({"delay": 0.0})
    for name in ("a", "b", "c"):
        assert np.allclose(plain.agents[name].q, networked.agents[name].q, rtol=1e-12, atol=1e-12)
    assert networked.network.guarantee.startswith("as without")


def test_constant_delay_holds_the_sender_z_of_t_minus_d():
    scenario, result = _run({"delay": 0.2}, duration=2.0, edge={"head_to_tail": {"delay": 0.05}})
    links = result.network.links
    t = result.t
    for k, link in enumerate(links):
        d = 0.05 if (link.edge, link.direction) == ("a--b", "head_to_tail") else 0.2
        lag = int(round(d * 100))
        sender = scenario.agents[link.sender].name
        seen = result.network.seen[:, k, 0]
        assert np.all(np.isnan(seen[:lag]))
        assert np.array_equal(seen[lag:], result.agents[sender].z[:-lag, 0])
        assert np.allclose(result.network.age[lag:, k], d)
    assert t[1] - t[0] == pytest.approx(0.01)
    assert "direct channel with delay" in result.network.guarantee


def test_loss_rates_and_seed():
    _, bern = _run({"loss": 0.2, "seed": 1}, duration=8.0)
    counts = bern.network.counts
    share = counts.lost.sum() / counts.sent.sum()
    n = counts.sent.sum()
    assert abs(share - 0.2) < 4 * np.sqrt(0.2 * 0.8 / n)
    _, burst = _run(
        {"loss": {"burst": {"p_enter": 0.05, "p_leave": 0.2}}, "seed": 1}, duration=20.0
    )
    share = burst.network.counts.lost.sum() / burst.network.counts.sent.sum()
    assert 0.12 < share < 0.28  # mean loss 0.05 / 0.25 = 0.2, correlated: a wider band
    _, again = _run({"loss": 0.2, "seed": 1}, duration=8.0)
    _, other = _run({"loss": 0.2, "seed": 2}, duration=8.0)
    assert np.array_equal(again.agents["a"].q, bern.agents["a"].q)
    assert not np.array_equal(other.agents["a"].q, bern.agents["a"].q)


def test_failed_agent_is_dropped_after_the_timeout_and_the_rest_agree():
    """A's radio fails at 1 s: B drops a--b after the 0.3 s timeout; B and C reach consensus."""
    _, result = _run({"delay": 0.02, "timeout": 0.3, "failures": [{"agent": "a", "at": 1.0}]}, 12.0)
    t = result.t
    links = result.network.links
    k_ab = next(
        k for k, lk in enumerate(links) if lk.edge == "a--b" and lk.direction == "tail_to_head"
    )
    active = result.network.active[:, k_ab]
    assert active[(t > 0.1) & (t < 1.0)].all()
    assert not active[t > 1.0 + 0.3 + 0.02 + 1e-9].any()
    assert active[t <= 1.0 + 0.3].any() and active[(t > 1.0) & (t <= 1.3)].all()
    assert result.team.edge_errors["b--c"][-1] < 1e-2
    assert result.team.edge_errors["a--b"][-1] > 1e-2


def test_edge_outage_drops_and_restores_the_edge():
    _, result = _run(
        {"timeout": 0.2, "failures": [{"edge": ["b", "c"], "at": 1.0, "until": 2.0}]}, 3.0
    )
    t = result.t
    k = next(k for k, lk in enumerate(result.network.links) if lk.edge == "b--c")
    active = result.network.active[:, k]
    assert active[(t > 0) & (t < 1.0)].all()
    assert not active[(t > 1.21) & (t < 2.0)].any()
    assert active[t >= 2.0].all()


def test_run_writes_the_network_outputs(tmp_path, capsys):
    import yaml

    data = copy.deepcopy(TEAM)
    data["duration"] = 4.0
    data["network"] = {
        "delay": {"uniform": [0.02, 0.08]},
        "loss": 0.1,
        "timeout": 0.5,
        "failures": [{"agent": "a", "at": 3.0}],
    }
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    out = tmp_path / "out"
    main(["run", str(path), "-o", str(out), "--quiet"])
    summary = json.loads((out / "summary.json").read_text())
    network = summary["network"]
    assert summary["agents"]["a"]["failed_at"] == 3.0
    assert "failed_at" not in summary["agents"]["b"]
    assert summary["team"]["consensus_excludes"] == ["a--b"]
    assert "no passivity" in network["guarantee"] or "failures" in network["guarantee"]
    for directions in network["edges"].values():
        for c in directions.values():
            assert c["sent"] == c["delivered"] + c["lost"] + c["in_flight"]
            assert 0.02 <= c["mean_delay"] <= 0.08 and c["max_delay"] <= 0.08
    arrays = np.load(out / "trajectory.npz")
    seen = arrays["network/a--b/tail_to_head/z_seen"]
    assert seen.shape == (arrays["t"].size, 1)
    assert (out / "figures" / "network.png").is_file()


# -- the scattering channel (docs/theory.md §9.7) ---------------------------------


def _rise(result):
    W = result.team.lyapunov
    return float(np.max(W - np.minimum.accumulate(W))) / float(W[0])


def test_scattering_with_constant_delays_is_passive_and_reaches_consensus():
    """0.1 s one way, 0.3 s the other: Σ H_d + springs + channel never rises (1e-8), consensus."""
    _, result = _run(
        {"channel": "scattering", "delay": 0.1, "impedance": 2.0},
        duration=30.0,
        edge={"head_to_tail": {"delay": 0.3}},
    )
    assert "constant delays" in result.network.guarantee
    assert _rise(result) <= 1e-8
    assert result.network.energy.min() >= 0.0 and result.network.energy.max() > 0.1
    for errors in result.team.edge_errors.values():
        assert errors[-1] < 1e-2
    # The channel's energy is part of the storage: without it the sum rises.
    W = result.team.lyapunov - result.network.energy
    assert np.max(W - np.minimum.accumulate(W)) > 1e-3


def test_scattering_under_loss_and_random_delays_creates_no_energy_and_does_not_drift():
    _, result = _run(
        {"channel": "scattering", "delay": {"uniform": [0.05, 0.3]}, "loss": 0.1, "seed": 4},
        duration=30.0,
    )
    assert result.network.counts.lost.sum() > 0 and result.network.counts.stale.sum() > 0
    assert _rise(result) <= 1e-8
    for errors in result.team.edge_errors.values():
        assert errors[-1] < 1e-2  # wave integrals: a lost wave is carried by the next message


def test_scattering_ends_start_as_the_edge_spring():
    """At t = 0 the two 2W springs on a rigid line hold exactly the edge's ½ eᵀWe (= V_c)."""
    from nhpbc.simulation.team import Team

    data = copy.deepcopy(TEAM)
    data["network"] = {"channel": "scattering", "delay": 0.1}
    scenario = scenario_from_dict(data)
    team = Team(scenario.agents, scenario.options, graph=scenario.graph, network=scenario.network)
    groups = team.build_groups("auto")
    network = team.make_network(groups, 0.01)
    z = np.array([[0.0], [2.0], [-1.0]])
    springs = network.scattering.spring_energy(z, network)
    edges_only = sum(
        0.5
        * float(e.weight[0, 0])
        * float(z[team.index[e.head], 0] - z[team.index[e.tail], 0] - e.offset[0]) ** 2
        for e in scenario.graph.edges
    )
    assert springs == pytest.approx(edges_only, rel=1e-14)
    # One step with an empty line: the springs lose what the line takes in, no more.
    waves = network.scattering.update(network, z)
    after = network.scattering.spring_energy(z, network)
    put_in = float(np.sum(waves[:, 1]))
    assert after < springs and after + put_in <= springs + 1e-12


@pytest.mark.parametrize("name", ["valk2018_pendulums_delay", "degroot_two_manipulators_delay"])
def test_shipped_constant_delay_scenarios_never_gain_energy(name):
    """The shipped scattering scenarios with constant delays: no rise beyond 1e-8 relative (5 s)."""
    import yaml
    from conftest import SCENARIOS

    data = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text(encoding="utf-8"))
    data["duration"] = 5.0
    scenario = scenario_from_dict(data, base_dir=SCENARIOS)
    result = simulate(
        scenario.agents, scenario.options, graph=scenario.graph, network=scenario.network
    )
    assert result.failure is None
    assert "constant delays" in result.network.guarantee
    assert _rise(result) <= 1e-8
    assert result.network.energy.max() > 0.0
