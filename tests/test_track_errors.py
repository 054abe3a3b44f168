"""Bad track data: each case raises TrackError (a ValueError) naming the file, line and reason."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hjspar import Track, TrackError
from hjspar._native import core
from hjspar.tracks import bundled

HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


def circle_lines(n: int = 64, radius: float = 40.0, w_right: float = 5.0, w_left: float = 5.0) -> list[str]:
    angle = 2 * np.pi * np.arange(n) / n
    return [f"{radius * math.cos(a)!r},{radius * math.sin(a)!r},{w_right},{w_left}\n" for a in angle]


def write(tmp_path: Path, lines: list[str], name: str = "track.csv") -> Path:
    path = tmp_path / name
    path.write_text(HEADER + "".join(lines), encoding="utf-8")
    return path


def error_of(path: Path) -> str:
    with pytest.raises(TrackError) as info:
        Track.from_csv(path)
    return str(info.value)


def test_track_error_is_a_value_error() -> None:
    assert issubclass(TrackError, ValueError)
    assert TrackError is core.TrackError


def test_a_valid_circle_loads(tmp_path: Path) -> None:
    assert Track.from_csv(write(tmp_path, circle_lines())).length == pytest.approx(2 * math.pi * 40, rel=1e-4)


def test_csv_variants_read_the_same(tmp_path: Path) -> None:
    lines = circle_lines()
    plain = Track.from_csv(write(tmp_path, lines, "plain.csv"))
    variant = tmp_path / "variant.csv"
    body = "".join(f" {line.rstrip()} \r\n" for line in lines[:30])
    signed = ["+" + line if not line.startswith("-") else line for line in lines[30:]]
    body += "\n# a comment between rows\n\n" + "".join(signed)
    variant.write_bytes(b"\xef\xbb\xbf" + (HEADER + body).encode())
    assert Track.from_csv(variant).fingerprint == plain.fingerprint


def test_missing_file_and_directory(tmp_path: Path) -> None:
    missing = tmp_path / "nope.csv"
    assert re.search(rf"{re.escape(str(missing))}: cannot open .*No such file", error_of(missing))
    assert "is a directory" in error_of(tmp_path)


def test_too_few_points(tmp_path: Path) -> None:
    assert "at least 4 points, got 3" in error_of(write(tmp_path, circle_lines(3)))
    assert "at least 4 points, got 0" in error_of(write(tmp_path, []))


@pytest.mark.parametrize(
    ("row", "expected"),
    [
        ("1.0,2.0,3.0\n", r":4: expected 4 comma-separated fields .* got 3"),
        ("1.0,2.0,3.0,4.0,5.0\n", r":4: expected 4 comma-separated fields .* got 5"),
        ("1.0;2.0;3.0;4.0\n", r":4: expected 4 .* got 1"),
        ("1.0,abc,3.0,4.0\n", r":4: field 2 \(y_m\) is not a number: 'abc'"),
        ("1.0,2.0,,4.0\n", r":4: field 3 \(w_tr_right_m\) is empty"),
        ("1.0,2.0,3.0,nan\n", r":4: field 4 \(w_tr_left_m\) is not finite: 'nan'"),
        ("-inf,2.0,3.0,4.0\n", r":4: field 1 \(x_m\) is not finite"),
        ("1e999,2.0,3.0,4.0\n", r":4: field 1 \(x_m\) is out of range"),
        ("+-1.0,2.0,3.0,4.0\n", r":4: field 1 \(x_m\) is not a number: '\+-1.0'"),
        ("1.0,2.0,3.0,4.0\x00\n", r":4: field 4 \(w_tr_left_m\) is not a number: '4.0\\x00'"),
    ],
)
def test_syntax_errors_name_the_line(tmp_path: Path, row: str, expected: str) -> None:
    lines = circle_lines()
    lines.insert(2, row)  # file line 4: the header is line 1
    path = write(tmp_path, lines)
    message = error_of(path)
    assert message.startswith(str(path))
    assert re.search(expected, message), message


def test_header_without_hash_gets_a_hint(tmp_path: Path) -> None:
    path = tmp_path / "noheader.csv"
    path.write_text("x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "".join(circle_lines()))
    assert "a header line must start with '#'" in error_of(path)


def test_non_positive_widths(tmp_path: Path) -> None:
    lines = circle_lines()
    lines[5] = lines[5].rsplit(",", 2)[0] + ",0.0,5.0\n"
    assert re.search(r":7: w_tr_right_m must be positive, got 0", error_of(write(tmp_path, lines)))
    lines = circle_lines()
    lines[9] = lines[9].rsplit(",", 1)[0] + ",-2\n"
    assert re.search(r":11: w_tr_left_m must be positive, got -2", error_of(write(tmp_path, lines)))


def test_duplicate_consecutive_points(tmp_path: Path) -> None:
    lines = circle_lines()
    lines.insert(10, lines[9])
    message = error_of(write(tmp_path, lines))
    assert re.search(r":12: duplicate of the previous point \(line 11\)", message), message


def test_explicitly_closed_loop(tmp_path: Path) -> None:
    lines = circle_lines()
    message = error_of(write(tmp_path, [*lines, lines[0]]))
    assert "the last point repeats the first (line 2)" in message
    assert "closes implicitly" in message


def test_open_loop(tmp_path: Path) -> None:
    message = error_of(write(tmp_path, circle_lines(64)[:40]))
    assert re.search(r":41: the loop is open: the last point is [0-9.]+ m from the first", message)
    assert "median point spacing" in message


def test_corner_tighter_than_the_width(tmp_path: Path) -> None:
    # Radius 10 m, 12 m to the left (the inside of a counter-clockwise circle).
    message = error_of(write(tmp_path, circle_lines(radius=10.0, w_left=12.0)))
    assert "the left boundary folds over itself" in message
    assert "a corner tighter than the track is wide" in message
    assert re.search(r":\d+: ", message)


def test_figure_eight_boundaries_cross(tmp_path: Path) -> None:
    t = 2 * np.pi * np.arange(200) / 200
    x, y = 100 * np.sin(t), 50 * np.sin(2 * t)
    lines = [f"{float(a)!r},{float(b)!r},4.0,4.0\n" for a, b in zip(x, y, strict=True)]
    message = error_of(write(tmp_path, lines))
    assert "boundar" in message and "cross" in message
    assert re.search(r"s = [0-9.]+ m \(line \d+\)", message), message


def test_parts_of_the_track_too_close(tmp_path: Path) -> None:
    # A long thin loop: two straights 10 m apart, 12 m wide track.
    straight = np.linspace(0, 200, 201)
    turn = np.linspace(-np.pi / 2, np.pi / 2, 31)[1:-1]
    x = np.concatenate([straight, 200 + 5 * np.cos(turn), straight[::-1], -5 * np.cos(turn)])
    y = np.concatenate([np.zeros(201), 5 + 5 * np.sin(turn), np.full(201, 10.0), 5 - 5 * np.sin(turn)])
    lines = [f"{float(a)!r},{float(b)!r},6.0,6.0\n" for a, b in zip(x, y, strict=True)]
    message = error_of(write(tmp_path, lines))
    assert "fold" in message or "cross" in message, message


def test_from_points_errors_name_rows() -> None:
    rows = np.array([[40 * math.cos(a), 40 * math.sin(a), 5.0, 5.0] for a in np.linspace(0, 6, 40)])
    bad = rows.copy()
    bad[7, 2] = np.nan
    with pytest.raises(TrackError, match=r"<points> row 7: w_tr_right_m is not finite"):
        Track.from_points(bad)
    with pytest.raises(TrackError, match=r"mine row 3: x_m = .* is beyond"):
        bad = rows.copy()
        bad[3, 0] = 1e300
        Track.from_points(bad, source="mine")
    with pytest.raises(ValueError, match=r"expected shape \(N, 4\)"):
        Track.from_points(rows[:, :3])


# ---------------------------------------------------------------------------------------------
# Fuzz: random corruptions of a valid file, each one certain to make the file invalid.

Mutation = Callable[[list[str], np.random.Generator], list[str]]
GARBAGE = [
    "abc",
    "",
    " ",
    "1.2.3",
    "0x",
    "nan",
    "inf",
    "-inf",
    "1e999",
    "--1",
    "1e",
    "\u00e9",
    "\x7f",
]


def _field_garbage(lines: list[str], rng: np.random.Generator) -> list[str]:
    i, k = rng.integers(len(lines)), rng.integers(4)
    fields = lines[i].rstrip("\n").split(",")
    fields[k] = GARBAGE[rng.integers(len(GARBAGE))]
    lines[i] = ",".join(fields) + "\n"
    return lines


def _column_count(lines: list[str], rng: np.random.Generator) -> list[str]:
    i = rng.integers(len(lines))
    fields = lines[i].rstrip("\n").split(",")
    fields = fields[: rng.integers(1, 4)] if rng.random() < 0.5 else [*fields, "1.0"]
    lines[i] = ",".join(fields) + "\n"
    return lines


def _bad_width(lines: list[str], rng: np.random.Generator) -> list[str]:
    i, k = rng.integers(len(lines)), 2 + rng.integers(2)
    fields = lines[i].rstrip("\n").split(",")
    fields[k] = repr(-float(rng.uniform(0, 10)) if rng.random() < 0.8 else 0.0)
    lines[i] = ",".join(fields) + "\n"
    return lines


def _duplicate_row(lines: list[str], rng: np.random.Generator) -> list[str]:
    i = rng.integers(len(lines))
    return [*lines[: i + 1], lines[i], *lines[i + 1 :]]


def _too_few(lines: list[str], rng: np.random.Generator) -> list[str]:
    start = rng.integers(len(lines) - 4)
    return lines[start : start + rng.integers(0, 4)]


def _open_loop(lines: list[str], rng: np.random.Generator) -> list[str]:
    n = len(lines)
    keep = int(n * rng.uniform(0.3, 0.8))
    start = rng.integers(n)
    return [lines[(start + k) % n] for k in range(keep)]


def _inner_width_huge(lines: list[str], rng: np.random.Generator) -> list[str]:
    # The oval runs counter-clockwise: the left edge is inside, 56 m across at most.
    i = rng.integers(len(lines))
    fields = lines[i].rstrip("\n").split(",")
    fields[3] = repr(float(rng.uniform(80, 5000)))
    lines[i] = ",".join(fields) + "\n"
    return lines


def _swap_far_rows(lines: list[str], rng: np.random.Generator) -> list[str]:
    n = len(lines)
    i = rng.integers(n)
    j = (i + rng.integers(n // 4, 3 * n // 4)) % n
    lines[i], lines[j] = lines[j], lines[i]
    return lines


def _junk_line(lines: list[str], rng: np.random.Generator) -> list[str]:
    junk = "".join(chr(c) for c in rng.integers(33, 127, rng.integers(1, 30)) if chr(c) != "#")
    i = rng.integers(len(lines) + 1)
    return [*lines[:i], (junk or "x") + "\n", *lines[i:]]


MUTATIONS: list[Mutation] = [
    _field_garbage,
    _column_count,
    _bad_width,
    _duplicate_row,
    _too_few,
    _open_loop,
    _inner_width_huge,
    _swap_far_rows,
    _junk_line,
]


def test_fuzz_broken_files_get_clear_errors(tmp_path: Path) -> None:
    # Every fourth point of the bundled oval (150 rows, 2 m apart) keeps each build fast.
    base = bundled("oval").read_text().splitlines(keepends=True)[1::4]
    assert Track.from_csv(write(tmp_path, base, "base.csv")).length > 290
    rng = np.random.default_rng(20261212)
    seen: dict[str, int] = {}
    for case in range(300):
        mutation = MUTATIONS[case % len(MUTATIONS)]
        path = write(tmp_path, mutation(list(base), rng), f"fuzz{case}.csv")
        with pytest.raises(TrackError) as info:
            Track.from_csv(path)
        message = str(info.value)
        assert message.startswith(str(path)), message
        names_a_place = re.search(r"\.csv:\d+: |\(line \d+\)", message) is not None
        assert names_a_place or "at least 4 points" in message, message
        seen[mutation.__name__] = seen.get(mutation.__name__, 0) + 1
    assert set(seen) == {m.__name__ for m in MUTATIONS}
