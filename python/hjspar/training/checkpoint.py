"""Training checkpoints that load without running code, and the guards of a run directory.

A checkpoint is three files in ``RUNDIR/checkpoint/``::

    learner_000000500.pt   networks, optimisers and torch RNG states: tensors in plain containers
                           (torch.save; read with ``torch.load(weights_only=True)``)
    replay_000000500.npz   the replay buffer (``np.load(allow_pickle=False)``)
    state.json             written last, naming the two files above: format, version, step,
                           config, numpy RNG states, the running episode, eval and episode rows

No file is unpickled: a crafted checkpoint can fail to load, never run code. The JSON keeps
NumPy arrays and scalars with their dtype (``{"__ndarray__": dtype, "shape", "data"}``) and
floats by their shortest exact repr, so every value loads back bit for bit and a resume
continues exactly.

The run directory itself: ``inputs.json`` records the SHA-256 of the value, VAE and critic files
a run started with and of the training code it runs (``training_code``); a resume refuses a
changed file or changed code, so that one run never mixes two versions of the algorithm. ``.lock``
is held (``flock``) by the one process writing the run.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch

from hjspar._atomic import atomic_write
from hjspar._torch_files import load_weights

try:
    import fcntl
except ImportError:  # not POSIX: no advisory locks, the run directory is not guarded
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "RunLock",
    "check_inputs",
    "check_resumable",
    "from_json",
    "has_checkpoint",
    "input_hashes",
    "read_checkpoint",
    "record_inputs",
    "training_code",
    "to_json",
    "write_checkpoint",
]

CHECKPOINT_FORMAT = "hjspar.train_checkpoint"
# 2: critics as QEnsemble stacks; 3: flat Adam states; 4: Q_S in the twins' ensemble;
# 5: no pickle (state.json + a weights-only learner file); 6: SPAR's own dueling Q_S and squashed
# pi_S, the replay buffer's failure column, intervention events; 7: the replay buffer's cost column
# (SAC-Lagrangian's cost critic; a version 6 buffer has no cost to train it on)
CHECKPOINT_VERSION = 7
STATE_FILE = "state.json"
LEGACY_STATE_FILE = "state.pt"  # versions 1-4: one pickled torch file
INPUTS_FILE = "inputs.json"
LOCK_FILE = ".lock"
INPUT_FIELDS = ("value", "vae", "critic")
_ARRAY_KEY = "__ndarray__"
_ARRAY_KINDS = "biuf"  # bool, signed and unsigned integers, floats: nothing that holds objects


# --- JSON with exact arrays ----------------------------------------------------------------


def to_json(obj: Any) -> Any:
    """``obj`` as JSON-ready data; arrays and NumPy scalars keep their dtype and exact values."""
    if isinstance(obj, (np.ndarray, np.generic)):
        array = np.asarray(obj)
        if array.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"checkpoint: cannot store an array of dtype {array.dtype}")
        return {_ARRAY_KEY: array.dtype.str, "shape": list(array.shape), "data": array.ravel().tolist()}
    if isinstance(obj, Mapping):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError("checkpoint: mapping keys must be strings")
        return {k: to_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json(v) for v in obj]
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"checkpoint: cannot store a {type(obj).__name__}")


def from_json(obj: Any) -> Any:
    """The inverse of :func:`to_json` (raises ValueError on an array it would not write)."""
    if isinstance(obj, dict):
        if _ARRAY_KEY in obj:
            return _array_from_json(obj)
        return {k: from_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [from_json(v) for v in obj]
    return obj


def _array_from_json(obj: dict[str, Any]) -> np.ndarray | np.generic:
    try:
        dtype = np.dtype(obj[_ARRAY_KEY])
        shape = tuple(int(n) for n in obj["shape"])
        data = obj["data"]
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"an array entry is malformed ({err})") from err
    if dtype.kind not in _ARRAY_KINDS:
        raise ValueError(f"an array entry has dtype {dtype}; expected booleans, integers or floats")
    if not isinstance(data, list) or len(data) != math.prod(shape):
        raise ValueError(f"an array entry of shape {shape} does not hold {math.prod(shape)} values")
    array = np.array(data, dtype=dtype).reshape(shape)
    return array[()] if shape == () else array


# --- checkpoint files ------------------------------------------------------------------------


def has_checkpoint(directory: Path) -> bool:
    """Whether ``directory`` holds a checkpoint, of this version or an older one."""
    return (directory / STATE_FILE).exists() or (directory / LEGACY_STATE_FILE).exists()


def check_resumable(directory: Path) -> None:
    """Raises ValueError unless ``directory`` holds a checkpoint this version can resume."""
    if (directory / STATE_FILE).exists():
        return
    if (directory / LEGACY_STATE_FILE).exists():
        raise ValueError(
            f"{directory / LEGACY_STATE_FILE}: a checkpoint of an older hjspar (version 4 or earlier, "
            "pickled); it is not loaded, since a pickle can run code: start a new run"
        )
    raise ValueError(f"{directory.parent}: no checkpoint to resume (expected {directory.name}/{STATE_FILE})")


def _learner_name(step: int) -> str:
    return f"learner_{step:09d}.pt"


def write_checkpoint(directory: Path, step: int, tensors: Mapping[str, Any], data: Mapping[str, Any]) -> Path:
    """Writes ``tensors`` (tensors in dicts and lists) as the learner file, then ``data`` with the
    format, version and that file's name as ``state.json`` (the commit point), then removes the
    learner and replay files the new state no longer names."""
    directory.mkdir(parents=True, exist_ok=True)
    learner_name = _learner_name(step)
    with atomic_write(directory / learner_name) as f:
        torch.save(dict(tensors), f)
    record = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "step": step}
    record |= {"learner_file": learner_name, **data}
    text = json.dumps(to_json(record), indent=1)
    path = directory / STATE_FILE
    with atomic_write(path, "w") as f:
        f.write(text)
    named = {learner_name, record.get("replay_file")}
    for pattern in ("learner_*.pt", "replay_*.npz"):
        for old in directory.glob(pattern):
            if old.name not in named:
                old.unlink()
    return path


def read_checkpoint(directory: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(tensors, data) of the checkpoint in ``directory``; ValueError naming the file otherwise."""
    check_resumable(directory)
    path = directory / STATE_FILE
    try:
        data = from_json(json.loads(path.read_text()))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as err:
        raise ValueError(f"{path}: not a readable checkpoint ({err})") from err
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not an hjspar training checkpoint")
    if data.get("version") != CHECKPOINT_VERSION:
        raise ValueError(
            f"{path}: checkpoint version {data.get('version')}, "
            f"this hjspar reads version {CHECKPOINT_VERSION}"
        )
    for key in ("learner_file", "replay_file"):
        _check_sibling(path, key, data.get(key))
    learner_path = directory / data["learner_file"]
    tensors = load_weights(learner_path, "learner file")
    if not isinstance(tensors, dict):
        raise ValueError(f"{learner_path}: holds a {type(tensors).__name__}, expected a dict of tensors")
    return tensors, data


def _check_sibling(state_path: Path, key: str, name: Any) -> None:
    """A file the state names must be a plain name inside the checkpoint folder."""
    if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
        raise ValueError(f"{state_path}: {key} must name a file in {state_path.parent}, got {name!r}")


# --- the run directory's inputs and lock -----------------------------------------------------


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's content (hex); ValueError naming the file where it cannot be read."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while chunk := f.read(1 << 20):
                digest.update(chunk)
    except OSError as err:
        raise ValueError(f"{path}: cannot read it ({err.strerror or err})") from err
    return digest.hexdigest()


# What a training run executes: the learners, networks, loop, envs, shield, track and value code
# and the compiled core. The CLIs, experiments' reports and pretraining do not change a run.
TRAINING_CODE = ("agents", "nn", "training", "envs", "wrappers", "data", "tracks")
TRAINING_MODULES = (
    "track.py",
    "track_value.py",
    "metrics.py",
    "value.py",
    "grid.py",
    "vehicle.py",
    "_npy.py",
)


def training_code() -> dict[str, str]:
    """{"sha256", "files"}: one digest over the training code's files (names and contents) of the
    installed package, its compiled ``_core`` included."""
    package = Path(__file__).resolve().parent.parent
    files = [p for d in TRAINING_CODE for p in (package / d).rglob("*") if p.suffix in (".py", ".csv")]
    files += (
        [package / m for m in TRAINING_MODULES]
        + sorted(package.glob("_core*.so"))
        + sorted(package.glob("_core*.pyd"))
    )
    digest = hashlib.sha256()
    for path in sorted(set(files)):
        digest.update(str(path.relative_to(package)).encode() + b"\0")
        digest.update(bytes.fromhex(file_sha256(path)))
    return {"sha256": digest.hexdigest(), "files": str(len(set(files)))}


def input_hashes(config: Any) -> dict[str, dict[str, str]]:
    """{field: {"path", "sha256"}} of the input files a configuration names (value, vae, critic)."""
    hashes = {}
    for field in INPUT_FIELDS:
        name = getattr(config, field, None)
        if name is not None:
            hashes[field] = {"path": str(name), "sha256": file_sha256(Path(name))}
    return hashes


def record_inputs(rundir: Path, hashes: Mapping[str, Any]) -> None:
    with atomic_write(rundir / INPUTS_FILE, "w") as f:
        json.dump(dict(hashes), f, indent=1)


def check_inputs(rundir: Path, hashes: Mapping[str, Mapping[str, str]]) -> None:
    """Refuses a resume whose input files differ from those the run started with."""
    path = rundir / INPUTS_FILE
    try:
        recorded = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise ValueError(f"{path}: missing (the run's record of its input files); start a new run") from err
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not readable ({err})") from err
    if not isinstance(recorded, dict):
        raise ValueError(f"{path}: expected a JSON object of input files")
    code_before, code_now = recorded.get("training_code"), hashes.get("training_code")
    if (
        isinstance(code_before, dict)
        and code_now is not None
        and code_before.get("sha256") != code_now["sha256"]
    ):
        raise ValueError(
            f"{path}: the training code changed since the run started (sha256 "
            f"{str(code_before.get('sha256'))[:12]}... recorded, {code_now['sha256'][:12]}... now); "
            "resume it with the code it started with, or start a new run"
        )
    for field in INPUT_FIELDS:
        before, now = recorded.get(field), hashes.get(field)
        if before is None and now is None:
            continue
        if not isinstance(before, dict) or now is None:
            started = before.get("path") if isinstance(before, dict) else None
            given = now["path"] if now else None
            raise ValueError(f"{path}: the run started with --{field} {started}, the resume gives {given}")
        if before.get("sha256") == now["sha256"]:
            continue
        raise ValueError(
            f"{now['path']}: changed since the run started (sha256 {before.get('sha256', '?')[:12]}... "
            f"recorded, {now['sha256'][:12]}... now); restore the original --{field} file or start a new run"
        )


class RunLock:
    """An exclusive ``flock`` on ``RUNDIR/.lock``: one process writes a run directory at a time.

    The lock goes with the open file: :meth:`release`, the file's garbage collection or the
    process's exit (a crash included) frees it.
    """

    def __init__(self, rundir: Path) -> None:
        self.path = rundir / LOCK_FILE
        rundir.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] | None = open(self.path, "a+")  # noqa: SIM115 (held until release)
        if fcntl is None:
            return
        try:
            fcntl.flock(self._file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            self._file.close()
            self._file = None
            raise ValueError(
                f"{rundir}: in use by another training process (it holds {self.path}); "
                "wait for it to end or pick another RUNDIR"
            ) from err
        self._file.truncate(0)
        self._file.write(f"{os.getpid()}\n")  # who holds it, for a person looking
        self._file.flush()

    def release(self) -> None:
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.close()  # closing the file frees the lock
            self._file = None
