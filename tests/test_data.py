"""Transition datasets: SPAR's crop, the sharded format, lazy reads, collection and its resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hjspar.data import (
    CROP_SHAPE,
    RECORD_FIELDS,
    DatasetWriter,
    collect,
    open_dataset,
    spar_crop,
)


def random_record(rng: np.random.Generator, episode: int, step: int, final: bool = False) -> dict:
    record = {}
    for name, (dtype, shape) in RECORD_FIELDS.items():
        if dtype == "uint8":
            record[name] = rng.integers(0, 256, size=shape, dtype=np.uint8)
        elif dtype == "bool":
            record[name] = bool(rng.integers(0, 2))
        else:
            record[name] = rng.normal(size=shape).astype(dtype)
    record |= {"episode": episode, "step": step, "final": final}
    return record


def write_records(path: Path, records: list[dict], shard_size: int) -> None:
    with DatasetWriter(path, {"test": True}, shard_size=shard_size) as writer:
        for record in records:
            writer.append(record)


def test_the_crop_resizes_the_width_and_keeps_rows_68_to_110() -> None:
    frame = np.zeros((144, 192, 3), dtype=np.uint8)
    frame[:, :, 0] = np.arange(192, dtype=np.uint8)[None, :]  # a horizontal ramp
    frame[:, :, 1] = np.arange(144, dtype=np.uint8)[:, None]  # a vertical ramp
    crop = spar_crop(frame)
    assert crop.shape == CROP_SHAPE == (42, 144, 3) and crop.dtype == np.uint8
    np.testing.assert_array_equal(crop[:, 0, 1], np.arange(68, 110))
    # column j samples source column (j + 0.5) * 4/3 - 0.5, the pixel-centre convention
    expected = np.clip(np.rint((np.arange(144) + 0.5) * 192 / 144 - 0.5), 0, 191)
    np.testing.assert_allclose(crop[0, :, 0], expected, atol=1)
    batch = spar_crop(np.stack([frame, frame]))
    assert batch.shape == (2, *CROP_SHAPE)
    with pytest.raises(ValueError, match="192x144 camera"):
        spar_crop(np.zeros((144, 144, 3), dtype=np.uint8))


def test_records_reload_bit_identically_across_shards(tmp_path: Path, rng: np.random.Generator) -> None:
    records = [random_record(rng, episode=i // 40, step=i % 40) for i in range(230)]
    write_records(tmp_path / "ds", records, shard_size=64)
    ds = open_dataset(tmp_path / "ds")
    assert len(ds) == 230 and len(ds.manifest["shards"]) == 4  # 64, 64, 64, 38
    for name, (dtype, shape) in RECORD_FIELDS.items():
        stored = ds[name][:]
        assert stored.dtype == np.dtype(dtype) and stored.shape == (230, *shape)
        expected = np.array([r[name] for r in records], dtype=dtype)
        np.testing.assert_array_equal(stored, expected)


def test_lazy_indexing_matches_numpy(tmp_path: Path, rng: np.random.Generator) -> None:
    records = [random_record(rng, episode=0, step=i) for i in range(100)]
    write_records(tmp_path / "ds", records, shard_size=30)
    speed = open_dataset(tmp_path / "ds")["speed"]
    whole = np.array([r["speed"] for r in records], dtype=np.float32)
    index = np.array([99, 3, 61, 3, 30, 29, 0])
    np.testing.assert_array_equal(speed[index], whole[index])
    np.testing.assert_array_equal(speed[5:95:7], whole[5:95:7])
    np.testing.assert_array_equal(speed[whole > 0], whole[whole > 0])
    np.testing.assert_array_equal(speed[index.reshape(7, 1)], whole[index.reshape(7, 1)])
    assert speed[-1] == whole[-1] and speed[31] == whole[31]
    np.testing.assert_array_equal(np.asarray(speed), whole)
    with pytest.raises(IndexError):
        speed[100]
    with pytest.raises(IndexError):
        speed[np.array([5, 100])]


def test_has_next_follows_episodes_and_final_records(tmp_path: Path, rng: np.random.Generator) -> None:
    records = [random_record(rng, 0, 0), random_record(rng, 0, 1, final=True)]
    records += [random_record(rng, 1, 0), random_record(rng, 1, 1)]  # cut: no final record
    records += [random_record(rng, 2, 0), random_record(rng, 2, 1, final=True)]
    write_records(tmp_path / "ds", records, shard_size=4)
    ds = open_dataset(tmp_path / "ds")
    np.testing.assert_array_equal(ds.has_next, [True, False, True, False, True, False])
    assert ds.episodes == 3


def test_a_dataset_is_not_overwritten_and_bad_input_is_named(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    write_records(tmp_path / "ds", [random_record(rng, 0, 0)], shard_size=4)
    with pytest.raises(ValueError, match="already holds a dataset"):
        DatasetWriter(tmp_path / "ds", {"test": True})
    with pytest.raises(ValueError, match="was collected with"):
        DatasetWriter(tmp_path / "ds", {"test": False}, resume=True)
    with pytest.raises(ValueError, match="missing fields"):
        DatasetWriter(tmp_path / "other", {}).append({"speed": 1.0})
    with pytest.raises(ValueError, match="manifest.json is missing"):
        open_dataset(tmp_path / "nowhere")
    (tmp_path / "ds" / "manifest.json").write_text("{ truncated")
    with pytest.raises(ValueError, match="manifest.json: not valid JSON"):
        open_dataset(tmp_path / "ds")


def test_a_missing_shard_file_is_reported(tmp_path: Path, rng: np.random.Generator) -> None:
    write_records(tmp_path / "ds", [random_record(rng, 0, i) for i in range(6)], shard_size=3)
    (tmp_path / "ds" / "shard_000001" / "image.npy").unlink()
    with pytest.raises(ValueError, match="shard_000001/image.npy is missing"):
        open_dataset(tmp_path / "ds")


def test_collection_resumes_after_a_crash(tmp_path: Path, oval_value_file: Path) -> None:
    out = tmp_path / "saferandom"
    settings = {"track": "oval", "value": oval_value_file, "margin": 3.0, "shard_size": 100}
    first = collect(out, steps=250, **settings)  # two shards and a 50-record tail
    assert first.records == 250 and len(open_dataset(out).manifest["shards"]) == 3
    # A crash while writing the next shard leaves a half-written directory behind.
    (out / "shard_000003.tmp").mkdir()
    (out / "shard_000003.tmp" / "image.npy").write_bytes(b"partial")
    with pytest.raises(ValueError, match="already holds a dataset"):
        collect(out, steps=400, **settings)
    resumed = collect(out, steps=400, resume=True, **settings)
    assert resumed.records == 400 and resumed.new_records == 150
    assert not (out / "shard_000003.tmp").exists()
    ds = open_dataset(out)
    assert len(ds) == 400
    episodes = ds["episode"][:]
    assert np.all(np.diff(episodes) >= 0)  # the resumed part continues with new episode ids
    assert episodes[250] > episodes[249]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["metadata"]["margin"] == 3.0 and manifest["metadata"]["collector"] == "SafeRandom"


def test_collected_records_are_consistent_and_deterministic(tmp_path: Path, oval_value_file: Path) -> None:
    settings = {"track": "oval", "value": oval_value_file, "margin": 3.0, "steps": 300, "shard_size": 128}
    collect(tmp_path / "a", **settings)
    collect(tmp_path / "b", **settings)
    a, b = open_dataset(tmp_path / "a"), open_dataset(tmp_path / "b")
    for name in RECORD_FIELDS:
        np.testing.assert_array_equal(a[name][:], b[name][:])
    final = a["final"][:]
    assert final.any()
    # No step is taken from a final record; every other record's action is in [-1, 1].
    actions = a["action"][:]
    np.testing.assert_array_equal(actions[final], 0)
    assert np.all(np.abs(actions[~final]) <= 1)
    intervened = a["intervened"][:]
    np.testing.assert_array_equal(actions[intervened & ~final], a["safe_action"][:][intervened & ~final])
    # The successor's speed is the state's speed after the step.
    nxt = np.flatnonzero(a.has_next)
    np.testing.assert_allclose(a["speed"][nxt + 1], a["state"][nxt + 1][:, 2], atol=1e-5)
    # The shard files are plain .npy: numpy alone reads them back.
    direct = np.load(tmp_path / "a" / "shard_000001" / "hj_value.npy")
    np.testing.assert_array_equal(direct, a["hj_value"][128:256])


def test_the_collect_cli_names_a_missing_value_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hjspar.cli.collect import main as collect_main

    missing = tmp_path / "none.hjv"
    args = ["--track", "oval", "--value", str(missing), "--steps", "10", "-o", str(tmp_path / "ds")]
    assert collect_main(args) == 2
    assert str(missing) in capsys.readouterr().err


def test_collection_reports_progress_within_an_episode(tmp_path: Path, oval_value_file: Path) -> None:
    calls: list[tuple[int, int]] = []
    collect(
        tmp_path / "ds",
        track="oval",
        value=oval_value_file,
        margin=4.2,
        dynamics="kinematic",  # the nominal model: the shield keeps the car on track
        steps=350,
        max_episode_steps=5000,
        progress=lambda done, target: calls.append((done, target)),
    )
    finals = np.flatnonzero(open_dataset(tmp_path / "ds")["final"][:])
    assert finals[0] == 349  # one episode, cut by the budget: no episode ended before
    assert calls == [(100, 350), (200, 350), (300, 350), (350, 350)]
