"""Agents as processes over zenoh: issue 15's speed targets, measured end to end.

1. **Lockstep.** ``ddr_formation`` (five differential drives, one-hop law)
   sampled at 1000 Hz for 4 s: wall time of the whole ``nhpbc launch``
   command (one process per agent, and ``--workers 2``) against that of
   ``nhpbc run`` on the same file. Target: within 5x. The same for
   ``valk2018_pendulums`` (three agents, so three processes) at 100 Hz for
   40 s, where the processes are not many more than the cores.
2. **Real time at 100 Hz, 5 s.** A ring of differential drives (the team of
   bench_team.py): 20 robots as 20 processes, and 100 robots in
   ``--workers 2``, the latter also with ``--rt-priority 10`` (SCHED_FIFO)
   where the system permits it. Deadline misses (target under 1 % per
   process) and the per-edge p99 latency, from each launch's summary.json.
3. **What one process costs per sample** (the reason for 2 on a small
   machine): the CPU time of one agent's loop at 100 Hz, fed by no
   neighbour, once paced by the wall clock (it sleeps between samples, as
   in a launch) and once run flat out; and the CPU that zenoh alone takes
   for 20 processes exchanging what the ring exchanges (two keys per agent,
   two neighbours), with no control loop.

Every launch and run is started as a subprocess and waited for with a
timeout. Writes benchmarks/results/launch.json.

Run: python benchmarks/bench_launch.py [repeats]
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_team import _ring  # noqa: E402

TIMEOUT = 600.0
FLAGS = ["--quiet", "--no-figures", "--no-scene"]


def _command(*args: str) -> float:
    """Wall time of ``nhpbc ARGS`` [s] (exit 0 or 1: a run that ends is measured)."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "nhpbc.cli", *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        cwd=ROOT,
    )
    wall = time.perf_counter() - start
    if done.returncode not in (0, 1):
        raise RuntimeError(f"nhpbc {' '.join(args)} exited {done.returncode}: {done.stderr[-800:]}")
    return wall


def _sampled(folder: Path, name: str, duration: float, rate: int) -> Path:
    """A shipped scenario, sampled at ``rate`` Hz for ``duration`` s, in ``folder``."""
    text = (ROOT / "scenarios" / f"{name}.yaml").read_text(encoding="utf-8")
    text = re.sub(
        r"^duration: .*$", f"duration: {duration}\ncontrol_rate: {rate}", text, flags=re.M
    )
    path = folder / f"{name}_{rate}Hz.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _ring_file(folder: Path, n: int) -> Path:
    data = _ring("ddr", n)
    data.update(duration=5.0, control_rate=100.0, log_rate=20.0)
    path = folder / f"ring_{n}.yaml"
    path.write_text(yaml.safe_dump(json.loads(json.dumps(data, default=float))), encoding="utf-8")
    return path


def lockstep(folder: Path, repeats: int, path: Path, scenario: str) -> dict:
    best = {"run": np.inf, "launch": np.inf, "launch_workers_2": np.inf}
    for k in range(repeats):  # interleaved: the machine's load affects all alike
        out = folder / f"lockstep_{k}"
        best["run"] = min(best["run"], _command("run", str(path), "-o", str(out / "run"), *FLAGS))
        best["launch"] = min(
            best["launch"], _command("launch", str(path), "-o", str(out / "l"), *FLAGS)
        )
        best["launch_workers_2"] = min(
            best["launch_workers_2"],
            _command("launch", str(path), "-o", str(out / "w"), "--workers", "2", *FLAGS),
        )
    return {
        "scenario": scenario,
        "wall_s": best,
        "launch_over_run": best["launch"] / best["run"],
        "launch_workers_2_over_run": best["launch_workers_2"] / best["run"],
        "target_within_5x": best["launch"] / best["run"] <= 5.0,
    }


def realtime(
    folder: Path, n: int, workers: int | None, repeats: int, priority: int | None = None
) -> dict:
    path = _ring_file(folder, n)
    runs = []
    for k in range(repeats):
        out = folder / f"realtime_{n}_{k}"
        args = ["launch", str(path), "-o", str(out), "--mode", "realtime", *FLAGS]
        if workers:
            args += ["--workers", str(workers)]
        if priority is not None:
            args += ["--rt-priority", str(priority)]
        wall = _command(*args)
        network = json.loads((out / "summary.json").read_text(encoding="utf-8"))["network"]
        ratios = [a["deadline_miss_ratio"] for a in network["agents"].values()]
        edges = network["edges"].values()
        runs.append(
            {
                "wall_s": wall,
                "worst_process_miss_ratio": max(ratios),
                "mean_miss_ratio": float(np.mean(ratios)),
                "p99_ms_largest_edge": max(e["p99_ms"] for e in edges),
                "p50_ms_median_edge": float(np.median([e["p50_ms"] for e in edges])),
                "max_ms": max(e["max_ms"] for e in edges),
                "lost": sum(e["lost"] for e in edges),
            }
        )
    return {
        "team": f"ring of {n} differential drives, 100 Hz, 5 s",
        "processes": workers or n,
        "rt_priority": priority,
        "runs": runs,
        "target_under_1_percent": all(r["worst_process_miss_ratio"] < 0.01 for r in runs),
    }


_LOOP = """
import json, queue, sys, time
from nhpbc.io import load_scenario
from nhpbc.distributed.agent_loop import run_agents

class Silent:  # no neighbour ever speaks: the loop's own cost
    def __init__(self): self.received = queue.Queue()
    def publish(self, *a): pass
    def subscribe(self, *a): pass
    def matched(self, *a): return True

scenario = load_scenario(sys.argv[1])
start = time.time() - 1e3 if sys.argv[2] == 'flat' else None
cpu = time.process_time()
part = run_agents(scenario, ['r3'], Silent(), mode='realtime', start=start)
print(json.dumps({'cpu_per_sample_ms': 1e3 * (time.process_time() - cpu) / part.steps}))
"""

_ZENOH = """
import json, queue, sys, time
import zenoh
i, n, base = (int(a) for a in sys.argv[1:4])
config = zenoh.Config()
config.insert_json5('mode', '"peer"')
config.insert_json5('listen/endpoints', json.dumps([f'tcp/127.0.0.1:{base + i}']))
peers = [f'tcp/127.0.0.1:{base + j}' for j in range(i)]
config.insert_json5('connect/endpoints', json.dumps(peers))
config.insert_json5('scouting/multicast/enabled', 'false')
session = zenoh.open(config)
received = queue.Queue()
keys = [f'ring/{(i + d) % n}/{k}' for d in (1, -1) for k in 'zb']
subscribers = [
    session.declare_subscriber(k, lambda s: received.put(s.payload.to_bytes())) for k in keys
]
publishers = [
    session.declare_publisher(f'ring/{i}/{k}', congestion_control=zenoh.CongestionControl.BLOCK,
                              priority=zenoh.Priority.REAL_TIME, express=True)
    for k in 'zb'
]
time.sleep(3.0)  # every peer connected
cpu, start, got = time.process_time(), time.monotonic(), 0
for k in range(500):
    delay = start + 0.01 * k - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    for p in publishers:
        p.put(bytes(40))
    while True:
        try:
            received.get_nowait(); got += 1
        except queue.Empty:
            break
print(json.dumps({'cpu_s': time.process_time() - cpu, 'received': got}), flush=True)
time.sleep(1.0)
session.close()
"""


def per_sample(folder: Path) -> dict:
    path = _ring_file(folder, 20)
    result = {}
    for pacing in ("paced", "flat"):
        done = subprocess.run(
            [sys.executable, "-c", _LOOP, str(path), pacing],
            capture_output=True, text=True, timeout=TIMEOUT, check=True,
        )  # fmt: skip
        result[f"loop_cpu_per_sample_ms_{pacing}"] = json.loads(done.stdout)["cpu_per_sample_ms"]
    n, base = 20, 29500 + os.getpid() % 400
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", _ZENOH, str(i), str(n), str(base)],
            stdout=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for i in range(n)
    ]
    try:
        outputs = [json.loads(p.communicate(timeout=120)[0]) for p in processes]
    finally:
        for p in processes:
            p.kill()
            p.wait()
    zenoh_cpu = sum(o["cpu_s"] for o in outputs)
    result["zenoh_only_20_processes_cores"] = zenoh_cpu / 5.0
    result["zenoh_only_cpu_per_sample_ms"] = 1e3 * zenoh_cpu / (n * 500)
    result["cores_needed_20_processes"] = (
        n * 100 * (result["loop_cpu_per_sample_ms_paced"] + result["zenoh_only_cpu_per_sample_ms"])
    ) / 1e3
    result["cores_available"] = os.cpu_count()
    return result


def _fifo_permitted() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    with tempfile.TemporaryDirectory(prefix="bench-launch-") as tmp:
        folder = Path(tmp)
        result = {
            "machine_cores": os.cpu_count(),
            "load_average_before": os.getloadavg(),
            "lockstep": lockstep(
                folder,
                repeats,
                _sampled(folder, "ddr_formation", 4.0, 1000),
                "ddr_formation, 1000 Hz, 4 s (4000 samples, one-hop law: two exchanges each)",
            ),
            "lockstep_3_processes": lockstep(
                folder,
                repeats,
                _sampled(folder, "valk2018_pendulums", 40.0, 100),
                "valk2018_pendulums, 100 Hz, 40 s (4000 samples, one exchange each)",
            ),
            "realtime_100_workers_2": realtime(folder, 100, 2, max(repeats, 3)),
            "realtime_100_workers_2_sched_fifo": realtime(folder, 100, 2, max(repeats, 3), 10)
            if _fifo_permitted()
            else None,
            "realtime_20_processes": realtime(folder, 20, None, repeats),
            "per_sample": per_sample(folder),
        }
    print(json.dumps(result, indent=2))
    out = ROOT / "benchmarks" / "results" / "launch.json"
    out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
