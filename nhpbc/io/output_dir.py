"""The output folder contract: nhpbc replaces only folders that it wrote itself.

A run is written into a hidden staging folder beside its destination and
moved into place at the end, so a failed or interrupted run never leaves a
half-written result and the previous result survives it. Every folder that
nhpbc writes holds a manifest, :data:`MANIFEST`, listing the files it wrote.
A destination is replaced only if it is empty or if every entry in it is
listed in its manifest; anything else (a folder of the user's, a run folder
in which the user put a file of their own) is refused before simulating,
with exit code 2 and the names of the files that are in the way. Even then
the old run is removed file by file from its manifest, so a file that
appears during the run is kept, never deleted.

The destination is normalised first (``.``, ``..``, a trailing ``/.``,
symbolic links), and refused if it is a mount point, contains the current
folder, or lies below a regular file. Errors of the file system while
saving (read-only, no space, name too long, busy) become a
:class:`SaveError` naming the path: the command line reports it with exit
code 1, since the run was simulated but could not be saved, and the
previous result is kept.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..exceptions import ConfigurationError, NhpbcError
from ..signals import deferred_signals

#: Name of the manifest in every folder nhpbc writes (a small JSON file).
MANIFEST = ".nhpbc-run.json"

#: How many of the files that are in the way an error message names.
_SHOWN = 5

#: Longest folder name most file systems accept [bytes].
_NAME_MAX = 255


class SaveError(NhpbcError):
    """A run could not be written to disk (read-only, full, busy, ...).

    Attributes:
        path: the folder or file that could not be written.
        reason: what the operating system said.
    """

    def __init__(
        self,
        path: Path | str,
        reason: str,
        kept: str = "",
        what: str = "the run was simulated but could not be saved to",
    ) -> None:
        self.path = str(path)
        self.reason = reason
        message = f"{what} {self.path}: {reason}"
        message += f"; {kept}" if kept else "; the folder is unchanged"
        super().__init__(message)


def os_reason(error: OSError) -> str:
    """Short text of an OSError: the system's words and the errno name."""
    name = errno.errorcode.get(error.errno or 0, "")
    text = error.strerror or str(error)
    return f"{text} ({name})" if name else text


def _umask() -> int:
    """The process umask (read without changing it where /proc allows)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def normalize_output(path: Path | str) -> Path:
    """Absolute, normalised destination: ``.``, ``..`` and links resolved."""
    return Path(os.path.realpath(os.path.abspath(os.fspath(path))))


def _entries(folder: Path) -> list[str]:
    """Every entry below ``folder`` as a relative POSIX path (links not followed)."""
    found: list[str] = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        rel = Path(root).relative_to(folder)
        for name in dirs + files:
            found.append((rel / name).as_posix())
    return found


def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The manifest of a folder nhpbc wrote, or None (missing or damaged)."""
    path = folder / MANIFEST
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > 1 << 20:
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("written_by") != "nhpbc":
        return None
    files = data.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return data


def _owned(manifest: dict[str, Any]) -> set[str]:
    """Entries a manifest accounts for: its files, their folders, itself."""
    owned = {MANIFEST}
    for name in manifest["files"]:
        parts = Path(name).parts
        if ".." in parts or Path(name).is_absolute():
            continue  # a manifest never lists such a path: do not trust it
        for i in range(1, len(parts) + 1):
            owned.add(Path(*parts[:i]).as_posix())
    return owned


def foreign_entries(folder: Path) -> list[str]:
    """Entries of ``folder`` that nhpbc did not write (empty: safe to replace)."""
    entries = _entries(folder)
    if not entries:
        return []
    manifest = read_manifest(folder)
    if manifest is None:
        return sorted(entries)
    owned = _owned(manifest)
    return sorted(entry for entry in entries if entry not in owned)


def _foreign_message(folder: Path, foreign: list[str], shown_path: str) -> tuple[str, str]:
    shown = ", ".join(foreign[:_SHOWN])
    if len(foreign) > _SHOWN:
        shown += f" and {len(foreign) - _SHOWN} more"
    if read_manifest(folder) is None:
        problem = (
            f"'{shown_path}' exists and is not a folder written by nhpbc (no {MANIFEST}); "
            f"it holds {shown}"
        )
    else:
        problem = (
            f"'{shown_path}' is an earlier nhpbc run but also holds files nhpbc did not "
            f"write: {shown}"
        )
    fix = (
        "nhpbc never replaces files it did not write: choose another --output, "
        "or move those files out of the folder"
    )
    return problem, fix


def check_output(path: Path | str, field: str = "--output") -> Path:
    """Check that a run may be written to ``path``; return the normalised folder.

    Raises:
        ConfigurationError: ``path`` is a file, lies below a file, is a mount
            point, contains the current folder, has a name too long, or is a
            folder that holds files nhpbc did not write.
    """
    destination = normalize_output(path)
    shown = os.fspath(path)
    if destination == destination.parent or os.path.ismount(destination):
        raise ConfigurationError(
            field,
            f"'{shown}' is a mount point; nhpbc replaces its output folder as a whole",
            "give a folder inside it",
        )
    if len(os.fsencode(destination.name)) > _NAME_MAX - 24:
        raise ConfigurationError(
            field,
            f"the folder name is {len(os.fsencode(destination.name))} bytes long",
            f"use a name of at most {_NAME_MAX - 24} bytes",
        )
    cwd = normalize_output(Path.cwd())
    if cwd == destination or destination in cwd.parents:
        raise ConfigurationError(
            field,
            f"'{shown}' is the current folder or contains it",
            "give a folder below the current one, e.g. out/run",
        )
    ancestor = destination.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigurationError(
            field,
            f"'{ancestor}' is a file, so it cannot hold the folder '{shown}'",
            "give a path whose parent folders are folders",
        )
    if destination.exists() or destination.is_symlink():
        if not destination.is_dir():
            raise ConfigurationError(
                field, f"'{shown}' exists and is not a folder", "give a folder path"
            )
        try:
            foreign = foreign_entries(destination)
        except OSError as error:
            raise ConfigurationError(
                field, f"cannot read '{shown}': {os_reason(error)}", "give another folder"
            ) from error
        if foreign:
            problem, fix = _foreign_message(destination, foreign, shown)
            raise ConfigurationError(field, problem, fix)
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigurationError(
            field, f"'{ancestor}' is not writable", "give a folder you may write to"
        )
    return destination


def _staging_prefix(destination: Path) -> str:
    # Short enough for any destination name the checks above let through.
    return f".{destination.name[:100]}.tmp-"


def _listing(folder: Path) -> list[str]:
    """Files below ``folder``, and folders left empty (relative POSIX paths), for its manifest."""
    files: list[str] = []
    for root, dirs, names in os.walk(folder, followlinks=False):
        rel = Path(root).relative_to(folder)
        files.extend((rel / name).as_posix() for name in names if name != MANIFEST)
        if not dirs and not names and rel != Path("."):
            files.append(rel.as_posix())  # an empty folder nhpbc made is its own too
    return sorted(files)


def write_manifest(folder: Path, files: Iterable[str]) -> None:
    """Write (or replace) the manifest of ``folder`` listing ``files``."""
    from .. import __version__

    data = {"written_by": "nhpbc", "version": __version__, "files": sorted(set(files))}
    temporary = folder / f"{MANIFEST}.tmp"
    with open(temporary, "w", encoding="utf-8") as stream:
        json.dump(data, stream, indent=1)
        stream.write("\n")
    os.replace(temporary, folder / MANIFEST)


def _unique_sibling(destination: Path, suffix: str) -> Path:
    """A path beside ``destination`` that does not exist yet: ``<name>.<suffix>[-k]``."""
    candidate = destination.with_name(f"{destination.name}.{suffix}")
    k = 1
    while candidate.exists() or candidate.is_symlink():
        k += 1
        candidate = destination.with_name(f"{destination.name}.{suffix}-{k}")
    return candidate


def _remove_run(folder: Path, manifest: dict[str, Any] | None) -> list[str]:
    """Delete what a manifest lists, then the folders left empty; return what is left."""
    if manifest is not None:
        owned = _owned(manifest)
        for name in sorted(owned, key=lambda n: -len(Path(n).parts)):
            path = folder / name
            try:
                if path.is_symlink() or path.is_file():
                    path.unlink()
                elif path.is_dir():
                    path.rmdir()  # only if empty: a file of the user's keeps its folder
            except OSError:
                continue
    try:
        folder.rmdir()
    except OSError:
        return _entries(folder) if folder.exists() else []
    return []


def _set_permissions(folder: Path) -> None:
    """Give the staging folder the mode a plain ``mkdir`` would (mkdtemp uses 0700)."""
    os.chmod(folder, 0o777 & ~_umask())


@contextmanager
def staged_output(destination: Path | str) -> Iterator[Path]:
    """Yield a staging folder that replaces ``destination`` on success.

    On any exception (KeyboardInterrupt included) the staging folder is
    removed and ``destination`` is left as it was. An error of the file
    system becomes :class:`SaveError`. SIGINT and SIGTERM that arrive while
    the files are written are held and raised when the writing ends, before
    the folder is moved into place (:func:`deferred_signals`).
    """
    destination = normalize_output(destination)
    try:
        destination.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(
            tempfile.mkdtemp(prefix=_staging_prefix(destination), dir=destination.parent)
        )
    except OSError as error:
        raise SaveError(destination, os_reason(error)) from error
    try:
        with deferred_signals():  # a signal meanwhile is raised here, at the end
            _set_permissions(staging)
            yield staging
            write_manifest(staging, _listing(staging))
    except OSError as error:
        shutil.rmtree(staging, ignore_errors=True)
        raise SaveError(destination, os_reason(error)) from error
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    try:
        with deferred_signals():  # the two renames and the removal of the old run
            _commit(staging, destination)
    except KeyboardInterrupt as stop:
        stop.saved = destination  # type: ignore[attr-defined]  # delivered once saved
        raise


def _commit(staging: Path, destination: Path) -> None:
    """Move ``staging`` to ``destination``, replacing an earlier run only.

    Two runs that finish at the same instant may both find no destination
    and race for the rename: the loser finds the winner's run and replaces it.
    """
    for _ in range(3):
        try:
            _commit_once(staging, destination)
            return
        except _Raced:
            continue
    shutil.rmtree(staging, ignore_errors=True)
    raise SaveError(destination, "another process keeps replacing it")


class _Raced(Exception):
    """The destination appeared between the check and the rename."""


def _commit_once(staging: Path, destination: Path) -> None:
    try:
        exists = destination.exists() or destination.is_symlink()
        foreign = foreign_entries(destination) if exists and destination.is_dir() else []
        if exists and not destination.is_dir():
            foreign = [destination.name]
    except OSError as error:
        shutil.rmtree(staging, ignore_errors=True)
        raise SaveError(destination, os_reason(error)) from error
    if foreign:
        # Someone put files there during the run: keep them and keep the run.
        aside = _keep_beside(staging, destination)
        raise SaveError(
            destination,
            f"files nhpbc did not write appeared in it during the run ({', '.join(foreign[:5])})",
            f"they are kept; the new results are in {aside}" if aside else "they are kept",
        )
    old: Path | None = None
    manifest = read_manifest(destination) if exists else None
    try:
        if exists and manifest is not None:
            old = Path(
                tempfile.mkdtemp(prefix=f".{destination.name[:100]}.old-", dir=destination.parent)
            )
            os.rmdir(old)
            os.replace(destination, old)
        # rename(2) replaces an empty folder atomically and refuses a non-empty one.
        os.replace(staging, destination)
    except OSError as error:
        if old is not None and not destination.exists():
            os.replace(old, destination)
        if error.errno in (errno.ENOTEMPTY, errno.EEXIST) and old is None:
            raise _Raced() from error
        shutil.rmtree(staging, ignore_errors=True)
        raise SaveError(destination, os_reason(error)) from error
    except BaseException:
        if old is not None and not destination.exists():
            os.replace(old, destination)
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if old is not None:
        left = _remove_run(old, manifest)
        if left:
            kept = _unique_sibling(destination, "kept")
            try:
                os.replace(old, kept)
            except OSError:
                kept = old
            print(
                f"nhpbc: warning: files nhpbc did not write were in the previous run "
                f"({', '.join(left[:5])}); they are kept in {kept}",
                file=sys.stderr,
            )


def _keep_beside(staging: Path, destination: Path) -> Path | None:
    """Rename a finished staging folder to a visible sibling of ``destination``."""
    aside = _unique_sibling(destination, "new")
    try:
        os.replace(staging, aside)
    except OSError:
        shutil.rmtree(staging, ignore_errors=True)
        return None
    return aside


def add_to_manifest(folder: Path, files: Iterable[str]) -> None:
    """Record more files that nhpbc wrote into an existing run (``nhpbc plot``)."""
    manifest = read_manifest(folder)
    if manifest is None:
        return
    write_manifest(folder, [*manifest["files"], *files])
