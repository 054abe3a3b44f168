"""Files the project reads are checked before they are trusted: value files (huge shapes, values
that are not finite floats, malformed metadata) and dataset manifests (names that leave the
folder, counts that disagree, truncated shards)."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import hjspar
from hjspar.data import DatasetWriter, open_dataset
from hjspar.data.dataset import RECORD_FIELDS
from hjspar.track_value import load_track_value

HUGE = (100_000, 100_000, 100, 100)  # 4e14 float32: NumPy would allocate it before reading


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _write_npz(path: Path, arrays: dict[str, np.ndarray], raw: dict[str, bytes] | None = None) -> Path:
    """An .npz of ``arrays`` plus entries of raw .npy bytes (headers that lie)."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asarray(array), allow_pickle=False)
            archive.writestr(name + ".npy", buffer.getvalue())
        for name, data in (raw or {}).items():
            archive.writestr(name + ".npy", data)
    return path


def _npy_header(shape: tuple[int, ...], descr: str = "<f4") -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": descr, "fortran_order": False, "shape": shape})
    return buffer.getvalue()


def _with_metadata(arrays: dict[str, np.ndarray], change) -> dict[str, np.ndarray]:  # noqa: ANN001
    meta = json.loads(str(arrays["metadata"]))
    change(meta)
    return arrays | {"metadata": np.array(json.dumps(meta))}


def test_a_huge_declared_shape_is_refused_before_allocation(tmp_path: Path, oval_value_file: Path) -> None:
    arrays = _arrays(oval_value_file)
    lying = {k: v for k, v in arrays.items() if k != "segment_0000"}
    path = _write_npz(tmp_path / "a.hjv", lying, {"segment_0000": _npy_header(HUGE) + b"\0" * 64})
    with pytest.raises(ValueError, match=r"segment 0 values: has shape \(100000"):
        load_track_value(path)

    def huge_grid(meta: dict) -> None:
        meta["segments"][0]["grid"]["shape"] = list(HUGE)

    path = _write_npz(
        tmp_path / "b.hjv", _with_metadata(lying, huge_grid), {"segment_0000": _npy_header(HUGE)}
    )
    with pytest.raises(ValueError, match="segment 0 values: holds 0 bytes of data, its header needs"):
        load_track_value(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda v: np.where(np.arange(v.size).reshape(v.shape) == 7, np.inf, v).astype(v.dtype),
            "1 nodes are NaN",
        ),
        (lambda v: np.full_like(v, np.nan), "NaN or infinite"),
        (lambda v: v.astype(np.int8), "dtype int8, expected float32"),
        (lambda v: v > 0, "dtype bool, expected float32"),
        (lambda v: v.astype(np.float64), "dtype float64, expected float32"),
    ],
)
def test_segment_values_must_be_finite_float32(
    tmp_path: Path, oval_value_file: Path, change, message: str
) -> None:  # noqa: ANN001
    arrays = _arrays(oval_value_file)
    arrays["segment_0001"] = change(arrays["segment_0001"])
    with pytest.raises(ValueError, match=message):
        load_track_value(_write_npz(tmp_path / "v.hjv", arrays))


@pytest.mark.parametrize(
    "change",
    [
        lambda m: m.clear() or m.update(format="hjspar.track_value", version=1),  # no segments
        lambda m: m["segments"][0].pop("grid"),
        lambda m: m["segments"].__setitem__(0, "segment"),
        lambda m: m["params"].update(unknown=1),
        lambda m: m.update(track=None),
    ],
)
def test_malformed_metadata_is_a_value_error(tmp_path: Path, oval_value_file: Path, change) -> None:  # noqa: ANN001
    arrays = _with_metadata(_arrays(oval_value_file), change)
    with pytest.raises(ValueError, match="not a complete hjspar track value file"):
        load_track_value(_write_npz(tmp_path / "v.hjv", arrays))
    listed = _arrays(oval_value_file) | {"metadata": np.array("[1, 2]")}
    with pytest.raises(ValueError, match="metadata is a JSON list"):
        load_track_value(_write_npz(tmp_path / "w.hjv", listed))


def test_a_value_file_with_a_lying_header_is_refused(tmp_path: Path) -> None:
    grid = hjspar.Grid([0, 0], [1, 1], [5, 5])
    meta = {"format": "hjspar.value", "version": 1, "grid": grid.to_dict()}
    path = _write_npz(
        tmp_path / "v.npz", {"metadata": np.array(json.dumps(meta))}, {"values": _npy_header(HUGE)}
    )
    with pytest.raises(
        ValueError, match=r"values: has shape \(100000, 100000, 100, 100\), expected \(5, 5\)"
    ):
        hjspar.load_value(path)


def _dataset(path: Path, records: int = 30, shard_size: int = 12) -> Path:
    rng = np.random.default_rng(0)
    with DatasetWriter(path, {"test": True}, shard_size=shard_size) as writer:
        for i in range(records):
            record = {name: np.zeros(shape, dtype) for name, (dtype, shape) in RECORD_FIELDS.items()}
            record |= {"episode": i // 10, "step": i % 10, "reward": rng.normal()}
            writer.append(record)
    return path


def _edit_manifest(path: Path, change) -> None:  # noqa: ANN001
    manifest = json.loads((path / "manifest.json").read_text())
    change(manifest)
    (path / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda m: m["shards"][0].update(name="../../outside"),
            "shard name '../../outside' is not of the form",
        ),
        (lambda m: m["shards"][0].update(name="/etc"), "shard name '/etc'"),
        (lambda m: m["fields"].update({"../../x": {"dtype": "uint8", "shape": []}}), "field name '../../x'"),
        (lambda m: m["fields"]["reward"].update(dtype="|O"), "field 'reward' has dtype object"),
        (lambda m: m["shards"][0].update(records="12"), "records '12'"),
        (lambda m: m.update(records=31), "lists 31 records, its shards hold 30"),
        (lambda m: m["shards"][1].update(records=13), "lists 30 records, its shards hold 31"),
    ],
)
def test_a_manifest_cannot_point_outside_or_disagree(tmp_path: Path, change, message: str) -> None:  # noqa: ANN001
    path = _dataset(tmp_path / "ds")
    (tmp_path / "outside").mkdir()
    _edit_manifest(path, change)
    with pytest.raises(ValueError, match=message):
        open_dataset(path)


def test_a_truncated_shard_is_named_when_the_dataset_opens(tmp_path: Path) -> None:
    path = _dataset(tmp_path / "ds")
    shard = path / "shard_000001" / "image.npy"
    shard.write_bytes(shard.read_bytes()[:-100])
    with pytest.raises(ValueError, match=r"shard_000001/image.npy: holds .* bytes of data, its header needs"):
        open_dataset(path)
    _dataset(tmp_path / "ds2")
    _edit_manifest(tmp_path / "ds2", lambda m: [m["shards"][0].update(records=11), m.update(records=29)])
    with pytest.raises(ValueError, match=r"shard_000000/\w+.npy: has shape \(12,.*expected \(11"):
        open_dataset(tmp_path / "ds2")
