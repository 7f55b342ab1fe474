import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import json  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory):
    """The main job, run once through the command line: (exit code, folder, summary, arrays)."""
    from nhpbc.cli import main

    out = tmp_path_factory.mktemp("paper") / "run"
    code = main(["run", str(SCENARIOS / "paper_single_robot.yaml"), "-o", str(out), "--quiet"])
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "trajectory.npz") as data:
        arrays = {key: data[key] for key in data.files}
    return code, out, summary, arrays


#: Lines that tests want shown in the terminal summary (e.g. deadlock counts).
REPORT: list[str] = []


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if REPORT:
        terminalreporter.section("nhpbc measurements")
        for line in REPORT:
            terminalreporter.write_line(line)


# tests/reference/nhpbc_ref is the frozen reference package, not tests
# (tests/reference/README.md): never collect anything in it.
collect_ignore = ["reference/nhpbc_ref"]
