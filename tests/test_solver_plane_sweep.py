"""The higher-order schemes' sweep by pieces of planes gives the line sweep's values bit for bit."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "reference"))
import make_plane_sweep_reference as plane_reference  # noqa: E402


@pytest.mark.parametrize("case", sorted(plane_reference.CASES))
def test_the_plane_sweep_reproduces_the_line_sweep_bit_for_bit(case: str) -> None:
    reference = np.load(Path(plane_reference.__file__).with_name("plane_sweep_reference.npz"))[case]
    values = plane_reference.solve_case(case)
    assert values.dtype == reference.dtype
    assert values.tobytes() == reference.tobytes()
