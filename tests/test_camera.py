"""The front camera: what it shows must tell a network where the edges are and where it heads."""

from __future__ import annotations

import numpy as np
import pytest

from hjspar._native import core
from sim_tracks import HALF_WIDTH, RADIUS, oval_points

sim = core.sim
ASPHALT, EDGE_LINE, CURB_RED, CURB_WHITE, GRASS, WALL, START_LINE, SKY = range(8)


@pytest.fixture(scope="module")
def scene() -> object:
    return sim.TrackScene(core.Track.from_points(oval_points(), "test-oval"))


@pytest.fixture(scope="module")
def camera() -> object:
    return sim.Camera()


def view(camera: object, scene: object, lateral: float = 0.0, yaw: float = 0.0, x: float = 60.0):
    """Rendered frame and materials from the bottom straight (heading +x) of the test oval."""
    return camera.render(scene, x, -RADIUS + lateral, yaw, segmentation=True)


def edge_columns(seg: np.ndarray, row: int) -> tuple[int, int]:
    """The innermost edge-line columns left and right of the image centre on one row."""
    cols = np.flatnonzero(seg[row] == EDGE_LINE)
    mid = seg.shape[1] // 2
    return int(cols[cols < mid].max()), int(cols[cols >= mid].min())


def test_frame_layout_sky_walls_asphalt(camera: object, scene: object) -> None:
    rgb, seg = view(camera, scene)
    assert rgb.shape == (144, 192, 3) and rgb.dtype == np.uint8
    assert seg.shape == (144, 192)
    # 0.7 m up with a 90 deg field of view, the horizon is the middle row (71.5): sky above,
    # the walls 12 m beyond the edges as a band on it, then grass, edge lines and the road.
    assert np.all(seg[:60] == SKY)
    assert np.mean(seg[72] == WALL) > 0.5
    assert np.any(seg[72:84] == GRASS) and np.any(seg[72:84] == EDGE_LINE)
    assert np.all(seg[90:] == ASPHALT)
    # Asphalt is textured, not flat.
    road = rgb[120:, 80:112].astype(float)
    assert road.std() > 2.0


def test_rendering_is_deterministic(camera: object, scene: object) -> None:
    a, _ = view(camera, scene, 1.3, 0.1)
    b, _ = view(camera, scene, 1.3, 0.1)
    np.testing.assert_array_equal(a, b)


def test_centred_car_sees_symmetric_edges(camera: object, scene: object) -> None:
    _, seg = view(camera, scene)
    left, right = edge_columns(seg, 76)
    assert abs((95.5 - left) - (right - 95.5)) <= 2


def test_lateral_offset_moves_the_near_edge_toward_the_middle(camera: object, scene: object) -> None:
    _, centred = view(camera, scene)
    _, shifted = view(camera, scene, lateral=3.0)  # 3 m towards the left edge
    left_c, right_c = edge_columns(centred, 76)
    left_s, right_s = edge_columns(shifted, 76)
    assert left_s > left_c + 10 and right_s > right_c + 10  # the whole road slides right


def test_heading_moves_the_vanishing_point(camera: object, scene: object) -> None:
    _, straight = view(camera, scene)
    _, turned = view(camera, scene, yaw=0.15)  # nose 8.6 deg to the left
    mid_straight = np.mean(edge_columns(straight, 76))
    mid_turned = np.mean(edge_columns(turned, 76))
    assert mid_turned > mid_straight + 10  # the road now lies to the right


def test_curbs_mark_the_inside_of_corners(camera: object, scene: object) -> None:
    # Entering the right-hand oval end (counter-clockwise: the track turns left).
    rgb, seg = camera.render(scene, 190.0, -RADIUS + 2.0, 0.5, segmentation=True)
    curbs = np.isin(seg, [CURB_RED, CURB_WHITE])
    assert curbs.sum() > 30
    rows, cols = np.nonzero(curbs)
    assert np.median(cols) < 110  # on the left: the inside of a left-hander
    assert np.any(seg == CURB_RED) and np.any(seg == CURB_WHITE)
    red = rgb[seg == CURB_RED].astype(int)
    # Mostly clearly red (far pixels average their footprint, red with white blocks).
    assert np.mean(red[:, 0] > red[:, 1] + 40) > 0.7


def test_other_sizes_and_bad_options(scene: object) -> None:
    options = sim.CameraOptions()
    options.width, options.height = 64, 48
    small = sim.Camera(options).render(scene, 60.0, -RADIUS, 0.0)
    assert small.shape == (48, 64, 3)
    options.width = 3
    with pytest.raises(ValueError, match="width"):
        sim.Camera(options)


def test_off_track_view_shows_the_wall_up_close(camera: object, scene: object) -> None:
    # Facing the outer wall from inside the run-off: a wall fills the middle of the frame.
    outer = -RADIUS - HALF_WIDTH - 6.0  # the camera (2.1 m ahead) is 3.9 m from the wall
    _, seg = camera.render(scene, 60.0, outer, -np.pi / 2, segmentation=True)
    assert np.mean(seg[62:86, 60:132] == WALL) > 0.9
    assert np.all(seg[:35] == SKY) and np.all(seg[92:] == GRASS)


def test_birdseye_draws_the_track_and_the_car(scene: object) -> None:
    img = scene.birdseye(60.0, -RADIUS, 0.1, 200, 200, [(60.0, -RADIUS, 0.0)])
    assert img.shape == (200, 200, 3)
    centre = img[98:102, 98:102].astype(int)
    assert np.all(centre[..., 2] > centre[..., 0])  # the blue car sits in the middle
    assert scene.material_at(60.0, -RADIUS + 3.0) == ASPHALT
    assert scene.material_at(60.0, -RADIUS + HALF_WIDTH - 0.1) == EDGE_LINE
    assert scene.material_at(60.0, -RADIUS + HALF_WIDTH + 5.0) == GRASS


def test_antialiasing_touches_only_grazing_rows(camera: object, scene: object) -> None:
    options = sim.CameraOptions()
    options.antialias_distance = float("inf")
    plain = sim.Camera(options).render(scene, 60.0, -RADIUS + 1.0, 0.05)
    smooth = camera.render(scene, 60.0, -RADIUS + 1.0, 0.05)
    # Ground within antialias_distance (4 m) ahead lies below row 71.5 + 0.7 * 96 / 4 = 88.3.
    np.testing.assert_array_equal(plain[89:], smooth[89:])
    assert np.any(plain[72:88] != smooth[72:88])
    np.testing.assert_array_equal(plain[:60], smooth[:60])
