"""Distributed IDA-PBC: graph, locality, team Lyapunov function, Valk & Keviczky 2018."""

import numpy as np
import pytest
import yaml
from conftest import SCENARIOS

from nhpbc.cli import main
from nhpbc.exceptions import ConfigurationError, NotFound
from nhpbc.io import load_scenario, scenario_from_dict
from nhpbc.simulation import simulate
from nhpbc.simulation.simulator import _Team
from nhpbc.team import CommunicationGraph, Edge, Leader, topology_edges


@pytest.fixture(scope="module")
def valk():
    return load_scenario(SCENARIOS / "valk2018_pendulums.yaml")


def _states(scenario, rng):
    team = _Team(scenario.agents, scenario.options)
    states = []
    for agent in scenario.agents:
        if agent.model.n == 2:
            q = np.array([rng.uniform(-1.0, 1.0), rng.uniform(-2, 2)])
        else:
            q = rng.uniform(-2, 2, agent.model.n)
        states.append(agent.model.reduce(q, rng.normal(0, 0.5, agent.model.n)))
    return team, states


def _inputs(team, states):
    """τ of every agent alone (one group per agent), each reading only its neighbours' z."""
    groups = team.build_groups("never")
    modes = [g.initial_modes(0.0, s) for g, s in zip(groups, states, strict=True)]
    return [tau[0] for tau in team.inputs(groups, states, modes, 0.0)]


def test_network_input_is_minus_the_gradient_of_V_c(valk):
    """u_i = -∂V_c/∂z_i, hence Ψ_i u_i = -∂V_c/∂q_i: checked by finite differences in q."""
    rng = np.random.default_rng(0)
    graph = valk.graph
    _, states = _states(valk, rng)
    h = 1e-6
    for i, agent in enumerate(valk.agents):
        controller = agent.controller
        z = {
            a.name: a.controller.compute_cooperative_variable(s.q)
            for a, s in zip(valk.agents, states, strict=True)
        }
        u = controller.compute_network_input(states[i], {n: z[n] for n in controller.neighbours})
        _, Psi = controller.variable.compute(states[i].q)
        numeric = np.zeros(agent.model.n)
        for k in range(agent.model.n):
            for sign in (1.0, -1.0):
                q = states[i].q.copy()
                q[k] += sign * h
                shifted = dict(z, **{agent.name: controller.compute_cooperative_variable(q)})
                numeric[k] += sign * graph.potential(shifted) / (2 * h)
        assert np.max(np.abs(-Psi @ u - numeric)) < 1e-5 * max(1.0, np.max(np.abs(numeric)))


def test_locality_non_neighbour_changes_nothing(valk):
    """D's neighbours are {E}: moving F leaves τ_D unchanged bit for bit (and changes τ_E)."""
    rng = np.random.default_rng(1)
    team, states = _states(valk, rng)
    before = _inputs(team, states)
    moved = list(states)
    F = valk.agents[2]
    moved[2] = F.model.reduce(states[2].q + 0.7, states[2].p_t - 0.3)
    after = _inputs(team, moved)
    assert np.array_equal(before[0], after[0])
    assert not np.array_equal(before[1], after[1])


def test_coupling_refuses_non_neighbours(valk):
    D = valk.agents[0].controller
    state = valk.agents[0].model.reduce(np.array([0.1, 0.0]), np.zeros(2))
    with pytest.raises(KeyError, match="non-neighbours"):
        D.compute_input(state, None, {"E": np.array([0.0]), "F": np.array([0.0])})
    with pytest.raises(KeyError):
        D.compute_input(state, None, {})


def test_valk2018_reaches_the_published_equilibrium(valk):
    result = simulate(valk.agents, valk.options, graph=valk.graph)
    z = {name: result.agents[name].z[-1, 0] for name in "DEF"}
    assert abs(z["E"] - z["D"] - 0.5) <= 1e-3
    assert abs(z["F"] - z["E"] - 0.5) <= 1e-3
    assert abs(z["F"] - 2.0) <= 1e-3
    for name in "DE":
        assert np.max(np.abs(result.agents[name].q[:, 0])) < np.pi / 2
    lyapunov = result.team.lyapunov
    rise = np.max(lyapunov - np.minimum.accumulate(lyapunov))
    assert rise <= 1e-8 * lyapunov[0]
    assert lyapunov[-1] < 0.8 * lyapunov[0]
    # THEORY §10: the D-E error is still about 1e-2 at 30 s.
    at_30 = result.team.edge_errors["D--E"][np.searchsorted(result.t, 30.0)]
    assert 1e-3 < at_30 < 5e-2


def test_topologies():
    names = ["a", "b", "c", "d"]
    assert topology_edges("line", names) == [("a", "b"), ("b", "c"), ("c", "d")]
    assert topology_edges("ring", names)[-1] == ("d", "a")
    assert len(topology_edges("complete", names)) == 6
    assert topology_edges("pairs", names) == [("a", "b"), ("c", "d")]
    with pytest.raises(NotFound, match="star"):
        topology_edges("star", names)


def test_graph_validation():
    with pytest.raises(NotFound, match="agent 'x'"):
        CommunicationGraph(["a", "b"], 1, [Edge("a", "x", 1.0, [0.0])])
    with pytest.raises(ConfigurationError, match="disconnected"):
        CommunicationGraph(
            ["a", "b", "c", "d"], 1, [Edge("a", "b", 1.0, [0.0]), Edge("c", "d", 1.0, [0.0])]
        )
    with pytest.raises(ConfigurationError, match="offset"):
        CommunicationGraph(["a", "b"], 2, [Edge("a", "b", 1.0, [0.0])])
    with pytest.raises(ConfigurationError, match="weight"):
        CommunicationGraph(["a", "b"], 1, [Edge("a", "b", -1.0, [0.0])])
    graph = CommunicationGraph(
        ["a", "b"], 1, [Edge("a", "b", 2.0, [0.5])], [Leader("b", 1.0, [1.0])]
    )
    assert graph.potential({"a": np.array([0.0]), "b": np.array([1.0])}) == pytest.approx(0.25)


def _valk_data():
    return yaml.safe_load((SCENARIOS / "valk2018_pendulums.yaml").read_text())


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda d: d["graph"]["edges"].append({"tail": "D", "head": "Q"}), "graph.edges[2]"),
        (
            lambda d: d["graph"]["edges"].pop(),
            "graph.edges",
        ),  # F only joins through a leader: cut off
        (lambda d: d["graph"]["edges"][0].update(offset=[0.5, 0.5]), "graph.edges[0].offset"),
        (lambda d: d["agents"][0].update(cooperative={"frame": "tip"}), "agents[0].cooperative"),
        (  # an agent without a goal that no edge names: nothing would drive it
            lambda d: d["agents"].append(
                {
                    "name": "G",
                    "model": {"type": "point_mass"},
                    "initial": {"q": [0.0]},
                    "controller": {"type": "passive", "K_v": 1.0},
                }
            ),
            "agents[3].controller.goal",
        ),
        (  # M_d = M, V_d = 0 is not matched on an underactuated model
            lambda d: d["agents"].append(
                {
                    "name": "P",
                    "model": {"type": "pvtol"},
                    "initial": {"q": [0, 0, 0]},
                    "controller": {"type": "passive", "K_v": 1.0},
                }
            ),
            "agents[3].controller.type",
        ),
        (
            lambda d: (
                d["agents"].append(
                    {
                        "name": "U",
                        "model": {"type": "pvtol"},
                        "initial": {"q": [0, 0, 0]},
                        "controller": {"type": "pvtol_ida_pbc", "K_d": 2.0},
                    }
                )
                or d["graph"]["edges"].append({"tail": "F", "head": "U"})
            ),
            "graph",
        ),
        (
            lambda d: (
                d["agents"].append(
                    {
                        "name": "W",
                        "model": {"type": "differential_drive"},
                        "initial": {"q": [0, 0, 0]},
                        "controller": {
                            "type": "pcd_ida_pbc",
                            "goal": {"s": [1, 1]},
                            "Q_s": 1,
                            "Q_r": 1,
                            "reduced_damping": 1,
                        },
                    }
                )
                or d["graph"]["edges"].append({"tail": "F", "head": "W"})
            ),
            "agents[3]",
        ),
    ],
)
def test_bad_team_input_exits_2(tmp_path, capsys, change, field):
    data = _valk_data()
    data["duration"] = 0.5
    change(data)
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet"]) == 2
    message = capsys.readouterr().err
    assert f"error: {field}" in message and "Traceback" not in message
    assert not (tmp_path / "out").exists()


def test_team_outputs(tmp_path):
    data = _valk_data()
    data["duration"] = 2.0
    out = tmp_path / "out"
    path = tmp_path / "team.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 1  # 2 s: no consensus yet
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["edges"]) == {"D--E", "E--F"} and summary["team"]["consensus"] is False
    with np.load(out / "trajectory.npz") as arrays:
        assert arrays["D/z"].shape[1] == 1 and "team/lyapunov" in arrays and "edges/D--E" in arrays
    assert (out / "figures" / "consensus.png").stat().st_size > 10_000
    scenario_from_dict(data, base_dir=SCENARIOS)


def test_paper_heterogeneous_end_effectors_meet_the_plates():
    scenario = load_scenario(SCENARIOS / "paper_heterogeneous.yaml")
    result = simulate(
        scenario.agents, scenario.options, graph=scenario.graph, avoidance=scenario.avoidance
    )
    # Robots and arms share the floor: nobody came near another's geometry.
    closest = result.avoidance.closest
    assert closest is not None and closest[0] > scenario.avoidance.safety_margin
    for key, errors in result.team.edge_errors.items():
        assert errors[-1] <= 0.01, key
        below = np.flatnonzero(errors > 0.01)
        assert below.size == 0 or result.t[below[-1]] < scenario.options.duration - 1.0
    for arm, robot in (("arm1", "robot1"), ("arm2", "robot2")):
        tip = result.agents[arm].z[-1]
        plate = result.agents[robot].z[-1]
        assert np.allclose(tip, plate, atol=0.01)
        assert abs(tip[2] - 0.14) < 0.01  # on top of the robot, not above it
    lyapunov = result.team.lyapunov
    assert np.max(lyapunov - np.minimum.accumulate(lyapunov)) <= 1e-8 * lyapunov[0]


def test_wheeled_team_point_must_be_above_the_axle(tmp_path, capsys):
    data = yaml.safe_load((SCENARIOS / "paper_heterogeneous.yaml").read_text())
    data["agents"][0]["cooperative"] = {"point": [0.1, 0.0, 0.14]}
    for agent in data["agents"]:
        if "urdf" in agent["model"]:
            agent["model"] = dict(
                agent["model"], urdf=str((SCENARIOS / agent["model"]["urdf"]).resolve())
            )
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["validate", str(path)]) == 2
    assert "agents[0].cooperative.point" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["ddr_formation", "pvtol_arms_docking"])
def test_formations_reach_consensus(name):
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    result = simulate(scenario.agents, scenario.options, graph=scenario.graph)
    for key, errors in result.team.edge_errors.items():
        assert errors[-1] <= 0.01, key
    lyapunov = result.team.lyapunov
    rise = np.max(lyapunov - np.minimum.accumulate(lyapunov))
    # Holonomic and underactuated agents, and wheeled agents under the one-hop law
    # (docs/theory.md §9.6): Σ H_d + V_c is a team Lyapunov function. The earlier
    # wheeled law rises (tests/test_wheeled_team_law.py).
    assert rise <= 1e-8 * lyapunov[0]


def test_wheeled_team_switches_to_branch_two_on_the_network_gradient():
    """In a team s* is unknown: branch 2 starts when ‖g‖ and ‖ṡ‖ are small, then θ → θ*."""
    data = yaml.safe_load((SCENARIOS / "ddr_formation.yaml").read_text())
    for agent in data["agents"]:
        agent["controller"] = dict(
            agent["controller"],
            goal={"r": [0.0]},
            Q_r_goal=2.0,
            switch={"position_threshold": 0.03, "velocity_threshold": 0.01},
        )
    data["duration"] = 50.0
    scenario = scenario_from_dict(data, base_dir=SCENARIOS)
    result = simulate(scenario.agents, scenario.options, graph=scenario.graph)
    assert {event.agent for event in result.events} == {"c", "a1", "a2", "a3", "a4"}
    assert all(
        event.guard == "branch_switch" and event.branch_after == 2 for event in result.events
    )
    for agent in scenario.agents:
        assert abs(result.agents[agent.name].q[-1, 2]) < 0.01
    assert max(errors[-1] for errors in result.team.edge_errors.values()) <= 0.01


def test_edge_tolerance_from_yaml(tmp_path):
    import json

    data = _valk_data()
    data["duration"] = 20.0
    data["tolerances"] = {"edge": 0.5}  # loose enough for 20 s
    path = tmp_path / "loose.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet", "--no-figures"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["team"]["consensus"] is True
    assert (
        max(edge["final_error"] for edge in summary["edges"].values()) > 0.01
    )  # it was the tolerance
