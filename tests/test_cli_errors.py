"""Every command line answers an ordinary mistake in one line naming the file, with exit status
2 and no traceback (as ``test_track_errors.py`` does for tracks): each CLI's ``main(argv)`` runs
in-process on the cases below. Also: a failed atomic write (a full disk) keeps the old file."""

from __future__ import annotations

import errno
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from hjspar import _atomic
from hjspar.cli import collect, experiment, plot, pretrain, sweep, train
from hjspar.data import DatasetWriter
from hjspar.data.dataset import RECORD_FIELDS
from hjspar.training import Trainer, preset

Main = Callable[[list[str]], int]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, oval_value_file: Path) -> dict[str, Path]:
    """The wrong inputs a user hands over by mistake, and places that cannot be written."""
    root = tmp_path_factory.mktemp("mistakes")
    np.save(root / "array.npy", np.zeros(3))
    (root / "track.csv").write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,5,5\n")
    (root / "a_file").write_text("")
    (root / "a_dir").mkdir()
    with np.load(oval_value_file) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["metadata"]))
    del meta["segments"][0]["grid"]
    with open(root / "bad_meta.hjv", "wb") as f:
        np.savez(f, **(arrays | {"metadata": np.array(json.dumps(meta))}))

    dataset = root / "dataset"
    with DatasetWriter(dataset, {"test": True}, shard_size=10) as writer:
        for i in range(25):
            record = {name: np.zeros(shape, dtype) for name, (dtype, shape) in RECORD_FIELDS.items()}
            writer.append(record | {"episode": i // 10, "step": i % 10})
    truncated = shutil.copytree(dataset, root / "truncated_dataset")
    image = truncated / "shard_000001" / "image.npy"
    image.write_bytes(image.read_bytes()[:-50])
    miscounted = shutil.copytree(dataset, root / "miscounted_dataset")
    manifest = json.loads((miscounted / "manifest.json").read_text())
    manifest["records"] = 30
    (miscounted / "manifest.json").write_text(json.dumps(manifest))

    run = root / "run"
    trainer = Trainer(
        preset("sac", track="oval", steps=20, warmup_steps=10, log_interval=10), run, progress=False
    )
    trainer.run()
    trainer.close()
    broken_config = shutil.copytree(run, root / "run_broken_config")
    (broken_config / "config.json").write_text('{"agent": "sac", "stepz": 3}')
    cut_replay = shutil.copytree(run, root / "run_cut_replay")
    state = json.loads((cut_replay / "checkpoint" / "state.json").read_text())
    replay = cut_replay / "checkpoint" / state["replay_file"]
    replay.write_bytes(replay.read_bytes()[:100])
    from hjspar.agents.spar import save_safety_critic
    from hjspar.nn import DuelingQNetwork

    dueling_critic = save_safety_critic(DuelingQNetwork(), None, root / "dueling_critic.pt", {})
    return {
        "dueling_critic": dueling_critic,
        "value": oval_value_file,
        "npy": root / "array.npy",
        "csv": root / "track.csv",
        "file": root / "a_file",
        "dir": root / "a_dir",
        "unwritable": root / "a_file" / "below_a_file",
        "bad_meta": root / "bad_meta.hjv",
        "dataset": dataset,
        "truncated": truncated,
        "miscounted": miscounted,
        "broken_config": broken_config,
        "cut_replay": cut_replay,
    }


NO_CUDA = not torch.cuda.is_available()

# (CLI name, argv with {placeholders} from the files fixture, what the message must say)
CASES: list[tuple[str, str, str]] = [
    ("plot", "{npy} -o {out}.png", "array.npy: not a complete hjspar track value file (it is a NumPy .npy"),
    ("plot", "{csv} -o {out}.png", "track.csv: not a complete hjspar track value file (it is not an .npz"),
    ("plot", "{bad_meta} -o {out}.png", "bad_meta.hjv: not a complete hjspar track value file"),
    ("plot", "{value} -o {dir}", "a_dir: is a directory"),
    ("plot", "{value} -o {unwritable}", "below_a_file: cannot write there"),
    ("sweep", "--track oval --value {npy} -o {out}", "array.npy: not a complete"),
    ("sweep", "--track oval --value {value} -o {file}", "a_file: is a file, expected a folder"),
    ("sweep", "--track oval --value {value} -o {unwritable}", "cannot make a folder there"),
    ("collect", "--track oval --value {csv} --steps 5 -o {out}", "track.csv: not a complete"),
    ("collect", "--track oval --value {bad_meta} --steps 5 -o {out}", "the metadata has no 'grid'"),
    ("collect", "--track oval --value {value} --steps 5 -o {file}", "a_file: is a file"),
    ("pretrain", "vae --data {truncated} -o {out}.pt", "shard_000001/image.npy: holds"),
    ("pretrain", "vae --data {miscounted} -o {out}.pt", "lists 30 records, its shards hold 25"),
    ("pretrain", "vae --data {dataset} -o {dir}", "a_dir: is a directory"),
    ("pretrain", "vae --data {dataset} -o {out}.pt --device cuda:99", "device 'cuda:99'"),
    ("pretrain", "critic --data {dataset} --vae {csv} -o {out}.pt", "track.csv: not a readable VAE file"),
    (
        "pretrain",
        "critic --data {dataset} --vae {csv} --value {npy} -o {out}.pt",
        "array.npy: not a complete",
    ),
    ("train", "--agent sac -o {file}", "a_file: is a file"),
    (
        "train",
        "--agent spar --track oval --no-warm-start --rescue-batch -1 -o {out}",
        "rescue_batch: expected >= 0",
    ),
    ("train", "--agent safesac --track oval --value {npy} -o {out}", "array.npy: not a complete"),
    ("train", "--agent sac --track oval --vae {csv} -o {out}", "track.csv: not a readable VAE file"),
    ("train", "--agent sac --track oval --device cuda:99 -o {out}", "device 'cuda:99'"),
    ("train", "-o {broken_config} --resume", "config.json: not a valid run configuration"),
    (
        "train",
        "--agent spar --no-warm-start --track oval --hj-fallback 5 -o {out}",
        "need the track's HJ value",
    ),
    ("train", "-o {cut_replay} --resume", ".npz: not a complete replay buffer file"),
    (
        "train",
        "--preset spar_residual --track oval --critic {dueling_critic} -o {out}",
        "dueling_critic.pt: a dueling safety critic, but SPAR's is residual",
    ),
    ("experiment", "table1 --value {npy} -o {out}", "array.npy: not a complete"),
    ("experiment", "table1 --value {value} -o {file}", "a_file: is a file"),
    ("experiment", "appendix-a --systems nothing -o {out}", "--systems: unknown"),
]
if NO_CUDA:
    CASES.append(("train", "--agent sac --track oval --device cuda -o {out}", "sees no CUDA GPU"))

MAINS: dict[str, Main] = {
    "plot": plot.main,
    "sweep": sweep.main,
    "collect": collect.main,
    "pretrain": pretrain.main,
    "train": train.main,
    "experiment": experiment.main,
}


@pytest.mark.parametrize(("cli", "args", "expected"), CASES)
def test_every_cli_answers_a_mistake_in_one_line(
    cli: str,
    args: str,
    expected: str,
    files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "new_output"
    argv = args.format(**files, out=out).split()
    assert MAINS[cli](argv) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    errors = [line for line in lines if ": error: " in line]
    assert len(errors) == 1 and errors[0].startswith("hjspar-"), captured.err
    assert expected in errors[0], errors[0]
    assert "Traceback" not in captured.err + captured.out
    assert not out.exists() and not out.with_suffix(".pt").exists(), "a refused command left output behind"


def test_a_failed_atomic_write_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "table.csv"
    target.write_text("old\n")

    def disk_full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(_atomic.os, "fsync", disk_full)
    expected = "No space left on device; the previous file is unchanged"
    with pytest.raises(OSError, match=expected) as err, _atomic.atomic_write(target, "w") as f:
        f.write("new\n")
    assert err.value.filename == str(target) and err.value.errno == errno.ENOSPC
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]  # the temporary is gone
    with (
        pytest.raises(OSError, match="nothing was written"),
        _atomic.atomic_write(tmp_path / "new.csv", "w") as f,
    ):
        f.write("new\n")
    assert not (tmp_path / "new.csv").exists()


def test_a_full_disk_is_one_line_from_a_cli(
    tmp_path: Path, oval_value_file: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def disk_full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(_atomic.os, "fsync", disk_full)
    out = tmp_path / "slices.png"
    assert plot.main([str(oval_value_file), "-o", str(out), "--headings", "0"]) == 2
    err = capsys.readouterr().err.strip()
    reason = "No space left on device; nothing was written and the partial copy removed"
    assert err == f"hjspar-plot: error: {out}: {reason}"
    assert list(tmp_path.iterdir()) == []
