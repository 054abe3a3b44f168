import numpy as np
import pytest

import hjspar


def test_coordinates_nodes_include_hi_except_on_periodic_axes() -> None:
    g = hjspar.Grid([0.0, -np.pi], [1.0, np.pi], [11, 8], periodic_dims=(1,))
    x, psi = g.coordinate_vectors
    assert x[0] == 0.0 and x[-1] == pytest.approx(1.0)
    assert g.spacing == pytest.approx((0.1, 2 * np.pi / 8))
    assert psi[0] == pytest.approx(-np.pi) and psi[-1] == pytest.approx(np.pi - 2 * np.pi / 8)
    assert g.states().shape == (11, 8, 2)
    assert g.size == 88 and g.ndim == 2 and g.periodic == (False, True)


def test_round_trips_through_dict() -> None:
    g = hjspar.Grid([0, 0, 0], [1, 2, 3], [3, 4, 5], periodic_dims=(2,))
    assert hjspar.Grid.from_dict(g.to_dict()) == g


@pytest.mark.parametrize(
    ("lo", "hi", "shape", "periodic", "message"),
    [
        ([], [], [], (), "at least one axis"),
        ([0.0], [1.0, 2.0], [3], (), "one entry per axis"),
        ([0.0], [0.0], [3], (), "hi must be greater than lo"),
        ([0.0], [np.inf], [3], (), "finite"),
        ([0.0], [1.0], [1], (), "at least 2 nodes"),
        ([0.0], [1.0], [2], (0,), "at least 3 nodes"),
        ([0.0], [1.0], [5], (3,), "does not exist"),
    ],
)
def test_degenerate_grids_are_rejected(lo, hi, shape, periodic, message) -> None:
    with pytest.raises(ValueError, match=message):
        hjspar.Grid(lo, hi, shape, periodic_dims=periodic)


@pytest.mark.parametrize("shape", [(5.7, 5), (5, float("nan")), (5, True), (5, "five")])
def test_a_shape_must_be_whole_node_counts(shape: tuple) -> None:
    with pytest.raises(ValueError, match="node counts"):
        hjspar.Grid([0, 0], [1, 1], shape)


def test_integral_shape_entries_are_accepted() -> None:
    assert hjspar.Grid([0, 0], [1, 1], (5.0, np.int64(7))).shape == (5, 7)
