"""The output folder contract (issue 17): nhpbc replaces only what it wrote itself."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from test_bad_input import BASE

from nhpbc.cli import main
from nhpbc.exceptions import ConfigurationError
from nhpbc.io import output_dir
from nhpbc.io.output_dir import MANIFEST, SaveError, check_output, staged_output


def _scenario(tmp_path: Path, **changes) -> Path:
    data = {**BASE, **changes}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def _run(path: Path, out: Path | str, *extra: str) -> int:
    return main(["run", str(path), "-o", str(out), "--quiet", "--no-figures", "--no-scene", *extra])


def _user_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "d"
    (folder / "chapters").mkdir(parents=True)
    (folder / "thesis.tex").write_text("x\n")
    (folder / "chapters" / "one.tex").write_text("y\n")
    return folder


@pytest.mark.parametrize("suffix", ["", "/.", "/", "/chapters/..", "/./chapters/../."])
def test_a_folder_of_the_users_is_refused_and_kept(tmp_path, capsys, monkeypatch, suffix):
    monkeypatch.chdir(tmp_path)
    folder = _user_folder(tmp_path)
    path = _scenario(tmp_path)
    assert _run(path, "d" + suffix) == 2
    err = capsys.readouterr().err
    assert err.startswith("nhpbc: error: --output: ") and err.count("\n") == 1
    assert "not a folder written by nhpbc" in err and "chapters, chapters/one.tex" in err
    assert "choose another --output" in err and "Traceback" not in err
    assert (folder / "thesis.tex").read_text() == "x\n"
    assert (folder / "chapters" / "one.tex").read_text() == "y\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "s.yaml"]


def test_many_foreign_files_are_counted_not_all_listed(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    for i in range(12):
        (folder / f"f{i:02d}.txt").write_text("x")
    with pytest.raises(ConfigurationError, match="and 7 more"):
        check_output(folder)


def test_a_run_is_marked_and_replaced_by_the_next(tmp_path):
    path, out = _scenario(tmp_path), tmp_path / "out"
    assert _run(path, out) in (0, 1)
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["written_by"] == "nhpbc"
    assert manifest["files"] == ["summary.json", "trajectory.npz"]
    first = (out / "summary.json").stat().st_mtime_ns
    assert _run(path, out) in (0, 1)
    assert (out / "summary.json").stat().st_mtime_ns >= first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.yaml"]


def test_a_users_file_in_an_earlier_run_is_refused_and_kept(tmp_path, capsys):
    path, out = _scenario(tmp_path), tmp_path / "out"
    assert _run(path, out) in (0, 1)
    (out / "notes.txt").write_text("mine")
    (out / "sub").mkdir()
    assert _run(path, out) == 2
    err = capsys.readouterr().err
    assert "an earlier nhpbc run but also holds files nhpbc did not write: notes.txt, sub" in err
    assert (out / "notes.txt").read_text() == "mine" and (out / "summary.json").is_file()


def test_a_damaged_manifest_makes_the_folder_foreign(tmp_path):
    path, out = _scenario(tmp_path), tmp_path / "out"
    assert _run(path, out) in (0, 1)
    (out / MANIFEST).write_text("{not json")
    with pytest.raises(ConfigurationError, match="not a folder written by nhpbc"):
        check_output(out)
    (out / MANIFEST).write_text(json.dumps({"written_by": "nhpbc", "files": ["../s.yaml"]}))
    with pytest.raises(ConfigurationError, match="summary.json"):
        check_output(out)  # a listed path out of the folder is ignored, not trusted


def test_an_empty_folder_is_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert _run(_scenario(tmp_path), out) in (0, 1)
    assert (out / "summary.json").is_file()


@pytest.mark.parametrize(
    ("target", "fragment"),
    [
        (".", "is the current folder or contains it"),
        ("..", "is the current folder or contains it"),
        ("f", "exists and is not a folder"),
        ("f/sub/run", "is a file, so it cannot hold the folder"),
        ("x" * 300, "bytes long"),
        ("/", "mount point"),
    ],
)
def test_impossible_destinations_are_refused_before_simulating(
    tmp_path, capsys, monkeypatch, target, fragment
):
    import nhpbc.simulation

    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("a file\n")
    monkeypatch.setattr(nhpbc.simulation, "simulate", lambda *a, **k: pytest.fail("simulated"))
    assert _run(_scenario(tmp_path), target) == 2
    err = capsys.readouterr().err
    assert err.startswith("nhpbc: error: --output: ") and fragment in err, err
    assert (tmp_path / "f").read_text() == "a file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "s.yaml"]


def test_a_mount_point_is_refused(monkeypatch, tmp_path):
    monkeypatch.setattr(os.path, "ismount", lambda path: str(path) == str(tmp_path / "m"))
    (tmp_path / "m").mkdir()
    with pytest.raises(ConfigurationError, match="mount point"):
        check_output(tmp_path / "m")


def test_a_symbolic_link_to_a_run_writes_at_its_target(tmp_path):
    path, real = _scenario(tmp_path), tmp_path / "real"
    assert _run(path, real) in (0, 1)
    (tmp_path / "link").symlink_to(real)
    assert _run(path, tmp_path / "link") in (0, 1)
    assert (tmp_path / "link").is_symlink() and (real / "summary.json").is_file()


@pytest.mark.parametrize(
    "code", [errno.ENOSPC, errno.EROFS, errno.ENAMETOOLONG, errno.EBUSY, errno.EDQUOT]
)
def test_an_io_error_while_saving_exits_one_and_keeps_the_earlier_run(
    tmp_path, capsys, monkeypatch, code
):
    import numpy as np

    path, out = _scenario(tmp_path), tmp_path / "out"
    assert _run(path, out) in (0, 1)
    before = (out / "summary.json").read_text()

    def fail(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(np, "savez", fail)
    assert _run(path, out) == 1
    err = capsys.readouterr().err
    prefix = f"nhpbc: error: the run was simulated but could not be saved to {out}: "
    assert err.startswith(prefix + os.strerror(code)), err
    assert errno.errorcode[code] in err and "the folder is unchanged" in err
    assert "Traceback" not in err and err.count("\n") == 1
    assert (out / "summary.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.yaml"]


def test_an_io_error_on_the_final_rename_keeps_the_earlier_run(tmp_path, capsys, monkeypatch):
    path, out = _scenario(tmp_path), tmp_path / "out"
    assert _run(path, out) in (0, 1)
    real = os.replace

    def replace(src, dst):
        if Path(dst) == out and ".out.tmp-" in str(src):  # the new run's rename only
            raise OSError(errno.EBUSY, os.strerror(errno.EBUSY))
        return real(src, dst)

    monkeypatch.setattr(output_dir.os, "replace", replace)
    assert _run(path, out) == 1
    assert "EBUSY" in capsys.readouterr().err
    assert (out / "summary.json").is_file() and (out / MANIFEST).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.yaml"]


def test_files_that_appear_during_the_run_are_kept_and_so_is_the_run(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(SaveError, match="appeared in it during the run") as caught:
        with staged_output(out) as staging:
            (staging / "summary.json").write_text("{}")
            (out / "late.txt").write_text("written by someone else meanwhile")
    assert (out / "late.txt").read_text().startswith("written by someone else")
    aside = tmp_path / "out.new"
    assert aside.is_dir() and (aside / "summary.json").is_file()
    assert str(aside) in str(caught.value)


def test_a_file_added_to_the_old_run_at_the_last_moment_is_kept(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    with staged_output(out) as staging:
        (staging / "summary.json").write_text("{}")
    real = output_dir.foreign_entries

    def late(folder):
        found = real(folder)
        (out / "late.txt").write_text("mine")  # after the check, before the swap
        return found

    monkeypatch.setattr(output_dir, "foreign_entries", late)
    with staged_output(out) as staging:
        (staging / "summary.json").write_text('{"new": 1}')
    assert (out / "summary.json").read_text() == '{"new": 1}'
    kept = tmp_path / "out.kept"
    assert (kept / "late.txt").read_text() == "mine"
    assert "late.txt" in capsys.readouterr().err


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o755), (0o077, 0o700), (0o002, 0o775)])
def test_the_output_folder_follows_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        with staged_output(tmp_path / "out") as staging:
            (staging / "a.txt").write_text("x")
    finally:
        os.umask(old)
    assert os.stat(tmp_path / "out").st_mode & 0o777 == mode


def test_an_empty_folder_nhpbc_made_is_listed_and_replaced(tmp_path):
    out = tmp_path / "out"
    with staged_output(out) as staging:
        (staging / "figures").mkdir()
        (staging / "summary.json").write_text("{}")
    assert json.loads((out / MANIFEST).read_text())["files"] == ["figures", "summary.json"]
    assert check_output(out) == out
    with staged_output(out) as staging:
        (staging / "summary.json").write_text("{}")
    assert not (out / "figures").exists()


def test_an_exception_while_staging_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        with staged_output(out) as staging:
            (staging / "a.txt").write_text("x")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def _start(tmp_path: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "nhpbc.cli", *args],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("kind", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_write_phase_cleans_up(tmp_path, kind):
    """SIGTERM cleans up like SIGINT: exit 130, no staging folder, the earlier run kept."""
    path = _scenario(tmp_path)
    out = tmp_path / "out"
    assert _run(path, out) in (0, 1)
    before = (out / "summary.json").read_text()
    # Stop the process inside the write phase: a sitecustomize-free way is to
    # slow the figures down and signal once the staging folder exists.
    slow = tmp_path / "slow.py"
    slow.write_text(
        "import sys, time\n"
        "import nhpbc.viz.figures as f\n"
        "real = f.draw_figures\n"
        "def draw(*a, **k):\n"
        "    print('writing', flush=True)\n"
        "    time.sleep(30)\n"
        "    return real(*a, **k)\n"
        "f.draw_figures = draw\n"
        "import nhpbc.cli\n"
        "sys.exit(nhpbc.cli.main(sys.argv[1:]))\n"
    )
    process = subprocess.Popen(
        [sys.executable, str(slow), "run", str(path), "-o", str(out), "--no-scene", "--quiet"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        assert process.stdout.readline().strip() == "writing"
        assert [p for p in tmp_path.iterdir() if p.name.startswith(".out.tmp-")]
        process.send_signal(kind)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130, err
    assert ("terminated" if kind == signal.SIGTERM else "interrupted") in err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.yaml", "slow.py"]
    assert (out / "summary.json").read_text() == before


def test_two_runs_to_one_folder_at_once_leave_one_valid_run(tmp_path):
    path, out = _scenario(tmp_path), tmp_path / "out"
    args = ["run", str(path), "-o", str(out), "--quiet", "--no-figures", "--no-scene"]
    processes = [_start(tmp_path, *args) for _ in range(2)]
    deadline = time.monotonic() + 120
    for process in processes:
        try:
            process.communicate(timeout=max(1.0, deadline - time.monotonic()))
        finally:
            process.kill()
    codes = sorted(p.returncode for p in processes)
    assert all(code in (0, 1) for code in codes), codes
    assert json.loads((out / "summary.json").read_text())["scenario"] == "bad_input_base"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.yaml"]


def test_a_place_that_is_not_writable_is_refused_before_simulating(tmp_path, monkeypatch):
    # As root, permission bits do not stop writes, so the check is exercised directly;
    # benchmarks/failure_paths.py also runs it on a read-only mount.
    real = os.access
    monkeypatch.setattr(
        output_dir.os,
        "access",
        lambda path, mode: False if Path(path) == tmp_path else real(path, mode),
    )
    with pytest.raises(ConfigurationError, match="is not writable"):
        check_output(tmp_path / "out")
    monkeypatch.setattr(output_dir.os, "access", real)
    assert check_output(tmp_path / "out") == tmp_path / "out"


def test_a_signal_while_writing_is_held_to_the_end_of_the_block(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        with staged_output(out) as staging:
            os.kill(os.getpid(), signal.SIGINT)  # held: the block goes on
            (staging / "after.txt").write_text("written after the signal")
            assert (staging / "after.txt").is_file()
    assert list(tmp_path.iterdir()) == []  # raised before the move: staging removed


def test_a_second_signal_while_writing_stops_at_once(tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        with staged_output(out) as staging:
            os.kill(os.getpid(), signal.SIGINT)
            assert "send it again to stop at once" in capsys.readouterr().err
            os.kill(os.getpid(), signal.SIGINT)  # raised here
            (staging / "never.txt").write_text("not reached")
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_signal_during_the_move_is_delivered_once_saved(tmp_path, monkeypatch):
    out = tmp_path / "out"
    real = output_dir._commit

    def commit(staging, destination):
        os.kill(os.getpid(), signal.SIGINT)
        real(staging, destination)

    monkeypatch.setattr(output_dir, "_commit", commit)
    with pytest.raises(KeyboardInterrupt) as caught:
        with staged_output(out) as staging:
            (staging / "summary.json").write_text("{}")
    assert caught.value.saved == out and (out / "summary.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
