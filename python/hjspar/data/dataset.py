"""Transition datasets on disk: NumPy shards with a JSON manifest, appendable and read lazily.

Layout of a dataset directory::

    manifest.json            format, field schema, completed shards, collection metadata
    shard_000000/image.npy   one .npy per field per shard (``RECORD_FIELDS``)
    shard_000000/speed.npy
    ...

Why NumPy shards: ``.npy`` files memory-map (``np.load(mmap_mode="r")``), so a 300k-frame set
(about 5.4 GB of crops) is read lazily, a batch at a time, on a 24 GiB machine; they need no
dependency beyond NumPy and any tool reads them. Each shard is written to a temporary directory,
flushed to disk and renamed into place, and only then listed in the manifest (itself replaced
atomically): a crash loses at most the shard in progress, never corrupts what is listed, and
``DatasetWriter(..., resume=True)`` appends after the last complete shard.

One record per observation. Record ``i`` describes the car at its state ``x_i`` (image, speed,
state, lx, hj_value, safe_action) and the step taken from it (action, agent_action, intervened,
reward, cost). Unless it is the last record of its episode (``final``), record ``i + 1`` is its
successor ``x_{i+1}``: frames are never stored twice. A final record ends its episode: no step
was taken from it (its step fields are zero), and ``terminated`` / ``violation`` say how the
episode ended (neither: truncated, by the step limit or the collection's budget). An episode
cut by a crash simply stops (``TransitionDataset.has_next`` is False at its last stored record).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hjspar._atomic import atomic_write
from hjspar._npy import check_npy_file
from hjspar.data.crop import CROP_SHAPE

__all__ = [
    "DATASET_FORMAT",
    "DATASET_VERSION",
    "RECORD_FIELDS",
    "DatasetWriter",
    "ShardedArray",
    "TransitionDataset",
    "open_dataset",
]

DATASET_FORMAT = "hjspar.transitions"
DATASET_VERSION = 1
MANIFEST = "manifest.json"
_SHARD_NAME = re.compile(r"shard_[0-9]{6}")
_FIELD_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

# name -> (dtype, shape of one record)
RECORD_FIELDS: dict[str, tuple[str, tuple[int, ...]]] = {
    "image": ("uint8", CROP_SHAPE),  # SPAR's 42x144 crop of the front camera
    "speed": ("float32", ()),  # |v|, m/s
    "state": ("float64", (4,)),  # true x, y, v, psi
    "lx": ("float32", ()),  # signed distance of the car centre to the track edge, m
    "hj_value": ("float32", ()),  # V of the nominal model at the state
    "safe_action": ("float32", (2,)),  # the HJ optimal safe action at the state
    "action": ("float32", (2,)),  # applied [steer, accel]
    "agent_action": ("float32", (2,)),  # what the agent asked for
    "intervened": ("bool", ()),  # the shield replaced the agent's action
    "reward": ("float32", ()),
    "cost": ("float32", ()),
    "episode": ("int64", ()),
    "step": ("int32", ()),  # steps taken in the episode before this record
    "final": ("bool", ()),  # the episode's last observation: no step was taken from it
    "terminated": ("bool", ()),  # (final records) ended by termination rather than truncation
    "violation": ("bool", ()),  # (final records) ended out of bounds
}


def _shard_name(index: int) -> str:
    return f"shard_{index:06d}"


def _read_manifest(path: Path) -> dict[str, Any]:
    file = path / MANIFEST
    try:
        manifest = json.loads(file.read_text())
    except FileNotFoundError as err:
        raise ValueError(f"{path}: not a dataset ({MANIFEST} is missing)") from err
    except json.JSONDecodeError as err:
        raise ValueError(f"{file}: not valid JSON ({err})") from err
    if manifest.get("format") != DATASET_FORMAT:
        raise ValueError(f"{file}: format is {manifest.get('format')!r}, expected {DATASET_FORMAT!r}")
    if manifest.get("version") != DATASET_VERSION:
        raise ValueError(f"{file}: version {manifest.get('version')} is not supported")
    return manifest


def _manifest_fields(file: Path, fields: Any) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """The manifest's field schema; a field name becomes a file name, so it must be a plain word."""
    if not isinstance(fields, dict) or not fields:
        raise ValueError(f"{file}: 'fields' must be an object of field specs")
    schema = {}
    for name, spec in fields.items():
        if not _FIELD_NAME.fullmatch(name):
            raise ValueError(f"{file}: field name {name!r} is not a plain name (letters, digits, _)")
        try:
            dtype = np.dtype(spec["dtype"])
            shape = tuple(int(n) for n in spec["shape"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{file}: field {name!r} needs a numeric dtype and a shape ({err})") from err
        if dtype.kind not in "biuf" or any(n < 0 for n in shape):
            raise ValueError(f"{file}: field {name!r} has dtype {dtype} and shape {shape}; expected numbers")
        schema[name] = (dtype, shape)
    return schema


def _manifest_shards(file: Path, manifest: dict[str, Any]) -> tuple[list[str], list[int]]:
    """Shard names (plain ``shard_NNNNNN`` names inside the dataset) and record counts, which
    must add up to the manifest's total."""
    shards = manifest.get("shards")
    if not isinstance(shards, list):
        raise ValueError(f"{file}: 'shards' must be a list")
    names, counts = [], []
    for entry in shards:
        name = entry.get("name") if isinstance(entry, dict) else None
        count = entry.get("records") if isinstance(entry, dict) else None
        if not isinstance(name, str) or not _SHARD_NAME.fullmatch(name):
            raise ValueError(f"{file}: shard name {name!r} is not of the form shard_NNNNNN")
        if not isinstance(count, int) or isinstance(count, bool) or count < 0:
            raise ValueError(f"{file}: shard {name} has records {count!r}, expected a count >= 0")
        names.append(name)
        counts.append(count)
    if manifest.get("records") != sum(counts):
        raise ValueError(f"{file}: lists {manifest.get('records')!r} records, its shards hold {sum(counts)}")
    return names, counts


class DatasetWriter:
    """Appends records to a dataset directory, one shard of ``shard_size`` records at a time.

    Args:
        path: the dataset directory. It must not hold a dataset unless ``resume``.
        metadata: JSON-serialisable facts about the collection (track, value file, margin, ...);
            on resume it must match what the manifest holds.
        shard_size: records per shard (10,000 crops are about 180 MB).
        resume: continue a dataset, discarding any shard that was never completed.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, Any],
        shard_size: int = 10_000,
        resume: bool = False,
    ) -> None:
        if shard_size < 1:
            raise ValueError(f"shard_size: expected >= 1, got {shard_size}")
        self.path = Path(path)
        self.shard_size = int(shard_size)
        self.metadata = json.loads(json.dumps(dict(metadata)))  # a plain, serialisable copy
        if (self.path / MANIFEST).exists():
            if not resume:
                raise ValueError(f"{self.path}: already holds a dataset; resume it or pick a new directory")
            self._manifest = _read_manifest(self.path)
            if self._manifest["metadata"] != self.metadata:
                raise ValueError(
                    f"{self.path}: was collected with {self._manifest['metadata']}, not {self.metadata}"
                )
            self._discard_incomplete_shards()
        else:
            self.path.mkdir(parents=True, exist_ok=True)
            self._manifest = {
                "format": DATASET_FORMAT,
                "version": DATASET_VERSION,
                "fields": {k: {"dtype": d, "shape": list(s)} for k, (d, s) in RECORD_FIELDS.items()},
                "shards": [],
                "records": 0,
                "next_episode": 0,
                "metadata": self.metadata,
            }
            self._write_manifest()
        self._buffer = {k: np.zeros((self.shard_size, *s), dtype=d) for k, (d, s) in RECORD_FIELDS.items()}
        self._filled = 0

    @property
    def records(self) -> int:
        """Records stored in completed shards plus those buffered."""
        return int(self._manifest["records"]) + self._filled

    @property
    def next_episode(self) -> int:
        """The first episode id not used by a completed shard (a resumed collection starts here)."""
        return int(self._manifest["next_episode"])

    def append(self, record: Mapping[str, Any]) -> None:
        """Adds one record: a mapping with every field of ``RECORD_FIELDS``."""
        missing = RECORD_FIELDS.keys() - record.keys()
        if missing:
            raise ValueError(f"record: missing fields {sorted(missing)}")
        row = self._filled
        for name, buffer in self._buffer.items():
            buffer[row] = record[name]
        self._filled += 1
        if self._filled == self.shard_size:
            self.flush()

    def flush(self) -> None:
        """Writes the buffered records as a shard (possibly short) and lists it in the manifest."""
        if self._filled == 0:
            return
        index = len(self._manifest["shards"])
        final_dir = self.path / _shard_name(index)
        tmp_dir = self.path / (_shard_name(index) + ".tmp")
        shutil.rmtree(tmp_dir, ignore_errors=True)
        tmp_dir.mkdir()
        for name, buffer in self._buffer.items():
            with open(tmp_dir / f"{name}.npy", "wb") as f:
                np.save(f, buffer[: self._filled])
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp_dir, final_dir)
        episodes = self._buffer["episode"][: self._filled]
        self._manifest["shards"].append({"name": final_dir.name, "records": self._filled})
        self._manifest["records"] += self._filled
        self._manifest["next_episode"] = max(self.next_episode, int(episodes.max()) + 1)
        self._write_manifest()
        self._filled = 0

    def close(self) -> None:
        self.flush()

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _write_manifest(self) -> None:
        with atomic_write(self.path / MANIFEST, "w") as f:
            json.dump(self._manifest, f, indent=1)

    def _discard_incomplete_shards(self) -> None:
        listed = {s["name"] for s in self._manifest["shards"]}
        for entry in self.path.glob("shard_*"):
            if entry.name not in listed:
                shutil.rmtree(entry, ignore_errors=True)


class ShardedArray:
    """One field across all shards, indexed like an array without loading it whole.

    ``a[i]``, ``a[start:stop:step]``, ``a[int_array]`` and ``a[bool_mask]`` return NumPy arrays;
    shards are memory-mapped on first use, so only the rows asked for are read.
    """

    def __init__(self, files: list[Path], counts: list[int], dtype: np.dtype, shape: tuple[int, ...]):
        self._files = files
        self._maps: list[np.ndarray | None] = [None] * len(files)
        self._offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.dtype = dtype
        self.shape = (int(self._offsets[-1]), *shape)

    def __len__(self) -> int:
        return self.shape[0]

    def _shard(self, index: int) -> np.ndarray:
        mapped = self._maps[index]
        if mapped is None:
            mapped = np.load(self._files[index], mmap_mode="r", allow_pickle=False)
            expected = (int(self._offsets[index + 1] - self._offsets[index]), *self.shape[1:])
            if mapped.shape != expected or mapped.dtype != self.dtype:
                raise ValueError(
                    f"{self._files[index]}: holds {mapped.dtype} {mapped.shape}, the manifest says "
                    f"{self.dtype} {expected}"
                )
            self._maps[index] = mapped
        return mapped

    def __getitem__(self, key: Any) -> np.ndarray:
        if isinstance(key, (int, np.integer)):
            i = int(key) + (len(self) if key < 0 else 0)
            if not 0 <= i < len(self):
                raise IndexError(f"index {key} is out of range for {len(self)} records")
            shard = int(np.searchsorted(self._offsets, i, side="right") - 1)
            return np.array(self._shard(shard)[i - self._offsets[shard]])
        if isinstance(key, slice):
            return self._gather(np.arange(*key.indices(len(self))))
        index = np.asarray(key)
        if index.dtype == bool:
            if index.shape != (len(self),):
                raise IndexError(f"boolean index: expected shape ({len(self)},), got {index.shape}")
            index = np.flatnonzero(index)
        if not np.issubdtype(index.dtype, np.integer):
            raise IndexError(f"index: expected integers, a slice or a boolean mask, got {index.dtype}")
        return self._gather(index)

    def _gather(self, index: np.ndarray) -> np.ndarray:
        flat = index.reshape(-1).astype(np.int64)
        flat = np.where(flat < 0, flat + len(self), flat)
        if flat.size and (flat.min() < 0 or flat.max() >= len(self)):
            raise IndexError(f"index out of range for {len(self)} records")
        out = np.empty((flat.size, *self.shape[1:]), dtype=self.dtype)
        shards = np.searchsorted(self._offsets, flat, side="right") - 1
        for shard in np.unique(shards):
            rows = np.flatnonzero(shards == shard)
            local = flat[rows] - self._offsets[shard]
            order = np.argsort(local, kind="stable")  # read each memory map front to back
            out[rows[order]] = self._shard(int(shard))[local[order]]
        return out.reshape((*index.shape, *self.shape[1:]))

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        whole = self[:]
        return whole if dtype is None else whole.astype(dtype)


class TransitionDataset:
    """A dataset directory written by :class:`DatasetWriter` (``hjspar-collect``), read lazily.

    ``ds["image"]`` etc. are :class:`ShardedArray` views; ``ds.has_next[i]`` says whether record
    ``i + 1`` is the successor of record ``i``.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.manifest = _read_manifest(self.path)
        file = self.path / MANIFEST
        fields = _manifest_fields(file, self.manifest.get("fields"))
        shards, counts = _manifest_shards(file, self.manifest)
        self.fields = tuple(fields)
        self._arrays: dict[str, ShardedArray] = {}
        for name, (dtype, shape) in fields.items():
            files = [self.path / shard / f"{name}.npy" for shard in shards]
            for shard_file, count in zip(files, counts, strict=True):
                if not shard_file.is_file():
                    raise ValueError(
                        f"{self.path}: shard file {shard_file.relative_to(self.path)} is missing"
                    )
                check_npy_file(shard_file, (count, *shape), (dtype.name,))  # truncated, or not as listed
            self._arrays[name] = ShardedArray(files, counts, dtype, shape)
        self._has_next: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.manifest["records"])

    def __getitem__(self, field: str) -> ShardedArray:
        try:
            return self._arrays[field]
        except KeyError:
            raise KeyError(f"no field {field!r}; the dataset has {', '.join(self.fields)}") from None

    @property
    def metadata(self) -> dict[str, Any]:
        return dict(self.manifest["metadata"])

    @property
    def has_next(self) -> np.ndarray:
        """(N,) bool: record i + 1 is record i's successor (same episode, i not final)."""
        if self._has_next is None:
            episode = self["episode"][:]
            final = self["final"][:]
            nxt = np.zeros(len(self), dtype=bool)
            nxt[:-1] = (episode[1:] == episode[:-1]) & ~final[:-1]
            self._has_next = nxt
        return self._has_next

    @property
    def episodes(self) -> int:
        return int(np.unique(self["episode"][:]).size) if len(self) else 0

    def size_on_disk(self) -> int:
        """Bytes of all shard files and the manifest."""
        return sum(f.stat().st_size for f in self.path.rglob("*") if f.is_file())

    def __repr__(self) -> str:
        shards = len(self.manifest["shards"])
        return f"TransitionDataset({str(self.path)!r}, {len(self):,} records, {shards} shards)"


def open_dataset(path: str | os.PathLike[str]) -> TransitionDataset:
    """Opens a dataset directory for lazy reading (raises ValueError naming what is wrong)."""
    return TransitionDataset(path)
