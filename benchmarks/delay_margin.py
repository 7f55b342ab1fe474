"""Delay margins: the largest constant delay at which a team still reaches consensus (issue 14).

For valk2018_pendulums (direct against scattering channel) and ddr_formation
(direct only: a wheeled member has no passive port for the scattering
channel), every link gets the same constant delay from a grid; a run
"reaches consensus" when it does not diverge and every edge and leader error
is within 1 cm at the end. Sampled runs (the network is stepped with the
control loop): valk2018 at 200 Hz for 40 s, ddr_formation at 1000 Hz for
25 s (at 250 Hz it diverges without any delay).
Writes benchmarks/results/delay_margin.json.

Run: python benchmarks/delay_margin.py [valk|ddr]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import yaml

from nhpbc.io import scenario_from_dict
from nhpbc.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "valk": ("valk2018_pendulums", 200.0, 40.0, ["direct", "scattering"], {"impedance": 10.0}),
    "ddr": ("ddr_formation", 1000.0, 25.0, ["direct"], {}),
}
DELAYS = {"valk": [0.0, 0.2, 0.5, 1.0], "ddr": [0.0, 0.01, 0.02, 0.05, 0.1, 0.2]}


def run(name: str, rate: float, duration: float, channel: str, delay: float, extra: dict) -> dict:
    """One run: its final errors and verdict."""
    data = yaml.safe_load((ROOT / "scenarios" / f"{name}.yaml").read_text(encoding="utf-8"))
    data.pop("integrator", None)
    data.update(duration=duration, control_rate=rate, log_rate=10.0)
    data["network"] = {"delay": delay, "channel": channel, "timeout": 10.0, **extra}
    scenario = scenario_from_dict(data, base_dir=ROOT / "scenarios")
    start = time.process_time()
    result = simulate(
        scenario.agents, scenario.options, graph=scenario.graph, network=scenario.network
    )
    errors = {k: float(v[-1]) for k, v in result.team.edge_errors.items()}
    errors.update({k: float(v[-1]) for k, v in result.team.leader_errors.items()})
    worst = max(errors.values())
    return {
        "channel": channel,
        "delay": delay,
        "diverged": result.failure is not None,
        "worst_final_error": worst,
        "consensus": result.failure is None and worst <= 0.01,
        "cpu_s": time.process_time() - start,
    }


def main(which: list[str]) -> None:
    """Run the cases named (``valk``, ``ddr``; ``valk=2,3`` adds delays to the runs kept)."""
    out = ROOT / "benchmarks" / "results" / "delay_margin.json"
    results = json.loads(out.read_text()) if out.exists() else {}
    for item in which:
        key, _, more = item.partition("=")
        name, rate, duration, channels, extra = CASES[key]
        rows = []
        if more:
            DELAYS[key] = [float(d) for d in more.split(",")]
            rows = list(results.get(name, {}).get("runs", []))
        for channel in channels:
            for delay in DELAYS[key]:
                row = run(
                    name, rate, duration, channel, delay, extra if channel == "scattering" else {}
                )
                print(name, row, flush=True)
                rows.append(row)
                results[name] = {"control_rate": rate, "duration": duration, "runs": rows}
                out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
        rows.sort(key=lambda r: (r["channel"], r["delay"]))
        margins = {}
        for channel in channels:
            ok = [r["delay"] for r in rows if r["channel"] == channel and r["consensus"]]
            failed = [r["delay"] for r in rows if r["channel"] == channel and not r["consensus"]]
            below = [d for d in ok if not failed or d < min(failed)]
            margins[channel] = {
                "largest_consensus_delay_before_first_failure": max(below) if below else None,
                "first_failing_delay": min(failed) if failed else None,
            }
        results[name] = {
            "control_rate": rate,
            "duration": duration,
            "runs": rows,
            "margins": margins,
        }
        out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main(sys.argv[1:] or ["valk", "ddr"])
