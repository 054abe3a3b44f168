"""Reading ``.npy`` arrays (alone or inside an ``.npz``) only after their header checks out.

NumPy allocates the array a header declares before it reads the data, so a crafted header of
a huge shape costs that memory (or a MemoryError) before any check. Here the header is read
first and compared with what the caller expects and with the bytes actually there.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from typing import IO

import numpy as np

__all__ = ["NpyHeader", "check_npy_file", "npz_array", "require_npz"]

# deflate compresses at most ~1032:1; an entry claiming more is not a real array
_MAX_DEFLATE_RATIO = 1100


class NpyHeader:
    """Shape, dtype and the data's byte count from an ``.npy`` header."""

    def __init__(self, f: IO[bytes]) -> None:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f"unsupported .npy format version {version}")
        self.shape: tuple[int, ...] = tuple(int(n) for n in shape)
        self.dtype: np.dtype = np.dtype(dtype)
        self.fortran = bool(fortran)
        self.header_bytes = f.tell()
        self.data_bytes = math.prod(self.shape) * self.dtype.itemsize

    def check(self, what: str, shape: tuple[int, ...] | None, dtypes: tuple[str, ...] | None) -> None:
        if self.dtype.hasobject:
            raise ValueError(f"{what}: holds Python objects (dtype {self.dtype}); expected numbers")
        if shape is not None and self.shape != tuple(shape):
            raise ValueError(f"{what}: has shape {self.shape}, expected {tuple(shape)}")
        if dtypes is not None and self.dtype.name not in dtypes:
            raise ValueError(f"{what}: has dtype {self.dtype}, expected {' or '.join(dtypes)}")


def check_npy_file(
    path: str | os.PathLike[str], shape: tuple[int, ...] | None = None, dtypes: tuple[str, ...] | None = None
) -> NpyHeader:
    """The header of the ``.npy`` file at ``path``, checked against ``shape`` / ``dtypes`` and
    against the file's size (a truncated file is refused here, naming it)."""
    try:
        with open(path, "rb") as f:
            header = NpyHeader(f)
            size = os.fstat(f.fileno()).st_size
    except (OSError, ValueError, EOFError) as err:
        raise ValueError(f"{path}: not a readable .npy array ({err})") from err
    header.check(str(path), shape, dtypes)
    if size != header.header_bytes + header.data_bytes:
        raise ValueError(
            f"{path}: holds {size - header.header_bytes:,} bytes of data, its header needs "
            f"{header.data_bytes:,} (a truncated or damaged file)"
        )
    return header


def npz_array(
    data: np.lib.npyio.NpzFile,
    key: str,
    what: str,
    shape: tuple[int, ...] | None = None,
    dtypes: tuple[str, ...] | None = None,
    archive_bytes: int | None = None,
) -> np.ndarray:
    """``data[key]`` read only once its header matches ``shape`` / ``dtypes`` and the zip entry's
    size (``what`` names the array in errors; ``archive_bytes`` is the .npz file's size)."""
    name = key if key.endswith(".npy") else key + ".npy"
    try:
        info = data.zip.getinfo(name)
    except KeyError as err:
        raise ValueError(f"{what} is missing") from err
    if info.compress_type == zipfile.ZIP_STORED:
        if info.compress_size != info.file_size:
            raise ValueError(f"{what}: a damaged zip entry (stored sizes differ)")
    elif info.file_size > _MAX_DEFLATE_RATIO * max(info.compress_size, 1):
        raise ValueError(f"{what}: claims {info.file_size:,} bytes from {info.compress_size:,} compressed")
    if archive_bytes is not None and info.compress_size > archive_bytes:
        raise ValueError(f"{what}: claims {info.compress_size:,} bytes, the file has {archive_bytes:,}")
    with data.zip.open(name) as f:
        header = NpyHeader(f)
    header.check(what, shape, dtypes)
    if info.file_size != header.header_bytes + header.data_bytes:
        raise ValueError(
            f"{what}: holds {info.file_size - header.header_bytes:,} bytes of data, its header needs "
            f"{header.data_bytes:,}"
        )
    return data[key]


def require_npz(path: str | os.PathLike[str]) -> None:
    """Raises ValueError unless ``path`` is a NumPy ``.npz`` archive, saying what it is instead
    (a ``.npy`` array or a CSV handed over by mistake); callers add the file and what they expected."""
    if not os.path.exists(path):
        raise ValueError("no such file")
    if os.path.isdir(path):
        raise ValueError("it is a directory")
    if zipfile.is_zipfile(path):
        return
    with open(path, "rb") as f:
        start = f.read(6)
    if start == b"\x93NUMPY":
        raise ValueError("it is a NumPy .npy array, not an .npz archive")
    raise ValueError("it is not an .npz archive (a CSV or text file, or a truncated download?)")


def npz_metadata(data: np.lib.npyio.NpzFile, size: int, expected_format: str, expected_version: int) -> dict:
    """The JSON ``metadata`` entry of an hjspar ``.npz`` file, checked to be an object of the
    expected format and version (``size``: the archive's bytes, for the header check)."""
    meta = json.loads(str(npz_array(data, "metadata", "metadata", shape=(), archive_bytes=size)))
    if not isinstance(meta, dict):
        raise ValueError(f"metadata is a JSON {type(meta).__name__}, expected an object")
    if meta.get("format") != expected_format:
        raise ValueError(f"format is {meta.get('format')!r}, expected {expected_format!r}")
    if meta.get("version") != expected_version:
        raise ValueError(f"format version {meta.get('version')} is not supported")
    return meta
