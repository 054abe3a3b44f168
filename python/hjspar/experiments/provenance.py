"""What an experiment's ``command.txt`` records: the command, the code, the versions, the machine."""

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

__all__ = ["git_commit", "provenance"]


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


def provenance(
    program: str,
    argv: Sequence[str],
    started: float,
    commit: str,
    extra: dict[str, str] | None = None,
) -> str:
    """The exact command, the code (``commit``, taken when the run started), the versions and
    the machine: the text of ``command.txt``."""
    import hjspar

    lines = {
        "command": shlex.join([program, *argv]),
        "started": datetime.datetime.fromtimestamp(started, datetime.timezone.utc).isoformat(),
        "wall_s": f"{time.time() - started:.1f}",
        "git_commit": commit,
        "hjspar": hjspar.__version__,
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "torch": _version("torch"),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, load average at end "
        + " ".join(f"{x:.2f}" for x in os.getloadavg()),
        **(extra or {}),
    }
    return "".join(f"{k}: {v}\n" for k, v in lines.items())
