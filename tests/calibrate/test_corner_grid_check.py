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



def test_partial_boards_are_found_with_consistent_labels(tmp_path):
    """Close views of `synth --preset boards` mostly leave the annulus: the visible part of the board is found,
    its corners sit on the true corners, and its labels are the true board coordinates up to one grid motion
    (rotation / reflection + translation: the part's own frame)."""
    import json

    from omnitrack.config.synth import SynthConfig
    from omnitrack.stages.synth import run

    out = run(None, SynthConfig(preset="boards", seed=1), tmp_path / "b", progress=False)
    truth = {v["image"]: v for v in json.loads((out / "boards" / "corners.json").read_text())["views"]}
    cs = C.detect_folder(C.list_images(out / "boards"), PATTERN, 1.0)
    parts = [v for v in cs.views if cs.method[v.image].startswith("sb-partial")]
    assert len(parts) >= 4 and len(cs.views) >= 6  # only 2 of the 12 views hold a whole board
    for v in parts:
        T = np.asarray(truth[v.image]["image_points"])
        O = np.asarray(truth[v.image]["object_points"])[:, :2] / 0.06
        d = np.linalg.norm(v.image_points[:, None] - T[None], axis=2)
        j = d.argmin(axis=1)
        assert d.min(axis=1).max() < 0.6, (v.image, d.min(axis=1).max())
        # labels: one affine grid map with an integer rotation/reflection part sends them to the true ones
        src = np.c_[v.object_points[:, :2], np.ones(len(j))]
        M, *_ = np.linalg.lstsq(src, O[j], rcond=None)
        np.testing.assert_allclose(src @ M, O[j], atol=1e-6)
        np.testing.assert_allclose(np.abs(np.linalg.det(M[:2])), 1.0, atol=1e-6)


def test_screen_views_sets_aside_mislabelled_views_and_gross_corners():
    from omnitrack.camera.calibrate import screen_views
    from omnitrack.camera.calibrate.corners import CornerSet, View
    from omnitrack.camera.calibrate.synthetic import board_views
    from omnitrack.config.calibrate import CalibrateConfig

    cam = get_preset("hyperbolic", 640, "ceiling", 2.8)
    cs, _ = board_views(cam, 10, pattern=(9, 6), square=30.0, sigma=0.2, rng=np.random.default_rng(4))
    cfg = CalibrateConfig()
    same, _ = screen_views(cs, cfg)
    assert [v.image for v in same.views] == [v.image for v in cs.views] and not same.failed
    views = list(cs.views)
    # view 6: a column of junctions skipped — the columns after it labelled one too far left
    v = views[6]
    obj = v.object_points.copy()
    skip = obj[:, 0] == 4 * 30.0  # the detector saw no junctions in column 4 ...
    right = obj[:, 0] > 4 * 30.0  # ... and labelled the columns after it one to the left
    obj[right, 0] -= 30.0
    views[6] = View(v.image, v.image_points[~skip], obj[~skip])
    # view 5: one corner on a background junction 15 px away
    w = views[5]
    pts = w.image_points.copy()
    pts[7] += (15.0, 0.0)
    views[5] = View(w.image, pts, w.object_points)
    bad = CornerSet(cs.image_size, views, {}, {x.image: "sb" for x in views})
    out, fit = screen_views(bad, cfg)
    assert views[6].image in out.failed and "inconsistent with the other views" in out.failed[views[6].image]
    assert [x.image for x in out.views] == [x.image for i, x in enumerate(views) if i != 6]
    five = next(x for x in out.views if x.image == w.image)
    assert len(five.image_points) == len(w.image_points) - 1
    assert "1 corner(s) set aside" in out.method[w.image]
    assert fit.rms < 0.3  # what is left fits at the noise level (σ = 0.2 px per coordinate)
