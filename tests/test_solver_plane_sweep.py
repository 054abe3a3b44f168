"""The higher-order schemes' sweep by pieces of planes gives the line sweep's values: bit for bit
in float32, and in float64 up to how the compiler fuses multiply-adds.

GCC contracts ``a * b + c`` into fused multiply-adds (its default ``-ffp-contract=fast``) by
context. Built for AVX2 the two sweeps fuse alike and agree bit for bit in every case. Built with
``-march=native`` on an AVX-512 machine (2026-12-24) the plane sweep fuses some float64 products
otherwise: 1,158 of the ENO2 case's 7,128 nodes differ, by at most 3.6e-15, from the line sweep
(the reference's commit, built on the same machine, reproduces the reference bit for bit). Both
built with ``-ffp-contract=off``, the two agree bit for bit there too, in every case: what
differs is the fusing, not the scheme.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "reference"))
import make_plane_sweep_reference as plane_reference  # noqa: E402

# float64: 16 units in the last place of the largest value (9.2 here), about 3e-14
FUSED_ULPS = 16


@pytest.mark.parametrize("case", sorted(plane_reference.CASES))
def test_the_plane_sweep_reproduces_the_line_sweep(case: str) -> None:
    reference = np.load(Path(plane_reference.__file__).with_name("plane_sweep_reference.npz"))[case]
    values = plane_reference.solve_case(case)
    assert values.dtype == reference.dtype
    if values.dtype == np.float32:
        assert values.tobytes() == reference.tobytes()
        return
    tolerance = FUSED_ULPS * np.finfo(values.dtype).eps * float(np.abs(reference).max())
    np.testing.assert_allclose(values, reference, rtol=0, atol=tolerance)
