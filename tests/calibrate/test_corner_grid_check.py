"""The grid check of the corner detection (corners.grid_outliers): mislabelled X-junctions are dropped, correct
corners of strongly distorted boards are kept."""

import numpy as np
import pytest

from omnitrack.camera.calibrate import corners as C
from omnitrack.camera.presets import get_preset
from omnitrack.synth import boards as B

PATTERN = (7, 5)


@pytest.fixture(scope="module")
def close_views():
    """Complete views of the close-board protocol on the 640 px hyperbolic rig (spacing varies up to ×5 across
    one board): the true corners, in detection order."""
    cam = get_preset("hyperbolic", 640, "ceiling", 2.8)
    views = B.board_layout(cam, 60, PATTERN, 0.06, np.random.default_rng(3))
    full = [np.asarray(v["image_points"], float) for v in views if v["complete"]]
    assert len(full) >= 4
    return full


def test_true_corners_of_distorted_boards_pass(close_views):
    for pts in close_views:
        score = C._neighbourhood_residuals(pts, PATTERN)
        assert np.nanmax(score) < 0.75 * C.GRID_TOL, np.nanmax(score)
        np.testing.assert_array_equal(C.grid_outliers(pts, PATTERN), pts)


@pytest.mark.parametrize("where", ["interior", "edge", "corner"])
def test_a_corner_on_the_neighbouring_junction_is_dropped(close_views, where):
    cols, rows = PATTERN
    for pts in close_views:
        g = pts.reshape(rows, cols, 2).copy()
        r, c = {"interior": (2, 3), "edge": (0, 3), "corner": (4, 0)}[where]
        g[r, c] = g[r, c + 1]  # labelled one junction off (its true neighbour's position)
        g[r, c + 1] = np.nan  # ... and that neighbour lost (the detector saw the junction once)
        out = C.grid_outliers(g.reshape(-1, 2), PATTERN)
        assert not np.isfinite(out[r * cols + c]).any()
        # nothing else goes: every other finite corner is kept unchanged
        keep = np.all(np.isfinite(g.reshape(-1, 2)), axis=1)
        keep[r * cols + c] = False
        np.testing.assert_array_equal(out[keep], g.reshape(-1, 2)[keep])


def test_a_shifted_run_of_a_row_is_dropped_worst_first(close_views):
    """SB's failure on a close synthetic board: two corners of a row each took the next junction's position."""
    cols, rows = PATTERN
    pts = close_views[0]
    g = pts.reshape(rows, cols, 2).copy()
    g[4, 1], g[4, 0] = g[4, 2].copy(), np.array([np.nan, np.nan])  # corner (1, 4) sits on (2, 4)'s junction
    g[4, 2] = np.nan
    out = C.grid_outliers(g.reshape(-1, 2), PATTERN).reshape(rows, cols, 2)
    assert not np.isfinite(out[4, 1]).any()
    assert int(np.sum(~np.all(np.isfinite(out), axis=2))) == 3  # the two lost corners and the mislabelled one

