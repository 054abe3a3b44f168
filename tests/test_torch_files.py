"""hjspar's torch files are read without running code, and a refused file says why in one line."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from hjspar._torch_files import load_weights


def test_tensors_and_plain_containers_load(tmp_path: Path) -> None:
    path = tmp_path / "ok.pt"
    torch.save({"format": "x", "weights": torch.arange(3.0), "info": {"epochs": 5}}, path)
    payload = load_weights(path, "test file")
    assert payload["info"] == {"epochs": 5} and torch.equal(payload["weights"], torch.arange(3.0))


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"x_m,y_m\n1,2\n", "not a file written by torch.save, or a truncated one"),
        (None, "not a file written by torch.save, or a truncated one"),  # cut in half
    ],
)
def test_a_file_that_is_not_torchs_is_refused_in_one_line(tmp_path: Path, content, reason) -> None:
    path = tmp_path / "bad.pt"
    if content is None:
        torch.save({"weights": torch.zeros(1000)}, path)
        content = path.read_bytes()[: path.stat().st_size // 2]
    path.write_bytes(content)
    with pytest.raises(ValueError, match="bad.pt: not a readable test file") as err:
        load_weights(path, "test file")
    assert reason in str(err.value) and "\n" not in str(err.value)


def test_a_missing_file_names_the_cause(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"missing.pt: not a readable test file \(No such file"):
        load_weights(tmp_path / "missing.pt", "test file")
