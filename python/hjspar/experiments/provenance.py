"""What an experiment's ``command.txt`` records: the command, the code, the versions, the machine.

The command names its files portably: a path inside the working directory relative to it, any
other as its file name, with the SHA-256 of each file it names (a record that lists one machine's
directories tells another reader nothing; a file's content hash tells which file it was)."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import shlex
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["git_commit", "portable_argv", "provenance"]


def git_commit() -> str:
    """The checkout's commit, with ``-dirty`` when it has uncommitted changes."""
    try:
        return subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=40"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _portable_path(token: str, cwd: Path) -> tuple[str, Path | None]:
    """(the token as recorded, the file it names or None): an absolute path relative to ``cwd``
    where it lies inside it, else its name."""
    if not os.path.isabs(token):
        return token, None
    path = Path(token)
    try:
        shown = str(path.relative_to(cwd))
    except ValueError:
        shown = path.name
    return shown, path if path.is_file() else None


def portable_argv(argv: Sequence[str], cwd: Path | None = None) -> tuple[list[str], dict[str, Path]]:
    """(``argv`` with its absolute paths made portable, {recorded name: file} of the files it
    names). ``--option=/a/path`` counts as a path too."""
    cwd = Path.cwd() if cwd is None else cwd
    shown: list[str] = []
    files: dict[str, Path] = {}
    for token in argv:
        option, eq, value = token.partition("=") if token.startswith("--") else ("", "", token)
        portable, path = _portable_path(value, cwd)
        shown.append(f"{option}{eq}{portable}")
        if path is not None:
            files[portable] = path
    return shown, files


def provenance(
    program: str,
    argv: Sequence[str],
    started: float,
    commit: str,
    extra: dict[str, str] | None = None,
) -> str:
    """The exact command, the code (``commit``, taken when the run started), the versions and
    the machine: the text of ``command.txt``. Paths are recorded portably (:func:`portable_argv`),
    each file with its SHA-256."""
    import hjspar
    from hjspar.training.checkpoint import file_sha256

    shown, files = portable_argv(argv)
    lines = {
        "command": shlex.join([program, *shown]),
        "started": datetime.datetime.fromtimestamp(started, datetime.timezone.utc).isoformat(),
        "wall_s": f"{time.time() - started:.1f}",
        "git_commit": commit,
        "hjspar": hjspar.__version__,
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "torch": _version("torch"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, load average at end "
        + " ".join(f"{x:.2f}" for x in os.getloadavg()),
        **{f"sha256 {name}": file_sha256(path) for name, path in files.items()},
        **(extra or {}),
    }
    return "".join(f"{k}: {v}\n" for k, v in lines.items())
