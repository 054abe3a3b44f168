"""command.txt names its files portably: no machine's directories, each file by its hash."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

from hjspar.experiments.provenance import portable_argv, provenance


def test_portable_argv_shortens_outside_paths_and_keeps_inside_ones(tmp_path: Path) -> None:
    work, elsewhere = tmp_path / "work", tmp_path / "inputs"
    (work / "results").mkdir(parents=True)
    elsewhere.mkdir()
    value = elsewhere / "thruxton.hjv"
    value.write_bytes(b"grid")
    vae = elsewhere / "vae.pt"
    argv = ["--value", str(value), f"--vae={vae}", "-o", str(work / "results"), "--steps", "5"]
    shown, files = portable_argv(argv, cwd=work)
    assert shown == ["--value", "thruxton.hjv", "--vae=vae.pt", "-o", "results", "--steps", "5"]
    assert files == {"thruxton.hjv": value}  # vae.pt does not exist; results is a directory


def test_provenance_records_no_absolute_path_and_hashes_each_file(tmp_path: Path, monkeypatch) -> None:
    inputs = tmp_path / "machine" / "inputs"
    inputs.mkdir(parents=True)
    value = inputs / "thruxton.hjv"
    value.write_bytes(b"grid")
    (tmp_path / "repo").mkdir()
    monkeypatch.chdir(tmp_path / "repo")
    text = provenance("hjspar-sweep", ["--value", str(value), "-o", "out"], time.time(), "abc123")
    assert str(tmp_path) not in text
    assert "command: hjspar-sweep --value thruxton.hjv -o out\n" in text
    assert f"sha256 thruxton.hjv: {hashlib.sha256(b'grid').hexdigest()}\n" in text
