"""Atomic file writes: write a sibling temporary file, flush it to disk, rename over the target;
and the checks that tell, before a long job, whether its outputs could be written."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO]:
    """Yields a file object; on success the content replaces ``path`` in one rename, on error the
    target is left as it was. Readers never see a partial file."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except OSError as err:  # a full disk, a quota, a vanished folder: say what is left
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        kept = "the previous file is unchanged" if target.exists() else "nothing was written"
        reason = err.strerror or str(err)
        raise OSError(err.errno, f"{reason}; {kept} and the partial copy removed", str(target)) from err
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _nearest_folder(path: Path) -> Path:
    """The nearest existing ancestor of ``path`` (the folders a write would create are not)."""
    folder = path.absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def _probe(folder: Path, label: Path) -> None:
    try:  # creates nothing that stays
        with tempfile.NamedTemporaryFile(dir=folder, prefix=f".{label.name}.", suffix=".probe"):
            pass
    except OSError as err:
        raise ValueError(f"{label}: cannot write there ({err.strerror or err})") from err


def check_writable_file(path: str | os.PathLike[str]) -> None:
    """Raises ValueError (naming ``path``) unless :func:`atomic_write` could write a file there:
    not a directory, below folders that exist or can be made, writable."""
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{target}: is a directory, expected a file name")
    folder = _nearest_folder(target.parent)
    if not folder.is_dir():
        raise ValueError(f"{target}: cannot write there ({folder} is not a folder)")
    _probe(folder, target)


def check_writable_dir(path: str | os.PathLike[str]) -> None:
    """Raises ValueError (naming ``path``) unless ``path`` is, or can be made, a writable folder."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise ValueError(f"{target}: is a file, expected a folder")
    folder = _nearest_folder(target)
    if not folder.is_dir():
        raise ValueError(f"{target}: cannot make a folder there ({folder} is not a folder)")
    _probe(folder, target)
