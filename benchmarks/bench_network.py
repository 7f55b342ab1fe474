"""Cost of the simulated network: a 100-robot team with and without ``network:`` (issue 14).

A ring of 100 differential drives (the team of bench_team.py) is run sampled
at 100 Hz for 2 s, once without a network section and once with a network
of random delays and loss ({uniform: [0.02, 0.1]} s, 5 % loss, timeout 0.5 s).
The best of ``REPEAT`` CPU times of each is kept and their ratio is written
to benchmarks/results/network.json (target: within 1.5x).

Run: python benchmarks/bench_network.py
"""

from __future__ import annotations

import copy
import json
import sys
import time
from pathlib import Path

from nhpbc.io import scenario_from_dict
from nhpbc.simulation import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_team import _ring  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REPEAT = 7
NETWORK = {"delay": {"uniform": [0.02, 0.1]}, "loss": 0.05, "timeout": 0.5, "seed": 1}


def once(data: dict) -> float:
    """CPU time of simulating ``data`` once [s] (loading not counted).

    CPU rather than wall time: the machine is shared, and waiting for a core
    is not the network's cost.
    """
    scenario = scenario_from_dict(copy.deepcopy(data))
    start = time.process_time()
    simulate(scenario.agents, scenario.options, graph=scenario.graph, network=scenario.network)
    return time.process_time() - start


def main() -> None:
    data = _ring("ddr", 100)
    data.update(duration=2.0, control_rate=100.0, log_rate=20.0)
    with_network = dict(data, network=NETWORK)
    # Interleaved, best of REPEAT each: the machine's load affects both alike.
    plain, networked = float("inf"), float("inf")
    for _ in range(REPEAT):
        plain = min(plain, once(data))
        networked = min(networked, once(with_network))
    result = {
        "team": "ring of 100 differential drives, sampled 100 Hz, 2 s simulated",
        "network": NETWORK,
        "without_network_cpu_s": plain,
        "with_network_cpu_s": networked,
        "ratio": networked / plain,
    }
    print(json.dumps(result, indent=2))
    out = ROOT / "benchmarks" / "results" / "network.json"
    out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
