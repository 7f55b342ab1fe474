import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import json  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def pytest_configure(config):
    """Ctrl-C as in a terminal, however pytest was started.

    A shell starts a background job (``cmd &``) with SIGINT ignored, and that
    is inherited by every process it starts. The tests that interrupt a run,
    a sweep or a launch would then wait for an interrupt that never comes.
    A Python handler here is reset to the default in every child at exec.
    """
    import signal

    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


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
