"""Near-miss negatives and the IoU rule for negatives (extract_features.negative_max_iou / near_misses)."""

import math

import numpy as np
import pytest

from omnitrack.config.features import FeaturesConfig
from omnitrack.errors import ConfigError
from omnitrack.evaluate.matching import polar_iou
from omnitrack.features.sampling import _overlaps, near_misses, negative_ok

PEOPLE = np.array([[0.05, 0.3, 80.0, 140.0],  # just past the seam
                   [3.0, 0.25, 100.0, 150.0],
                   [3.3, 0.25, 100.0, 150.0]])  # a close neighbour of the second


def test_near_misses_stay_below_the_iou_limit_and_near_their_person():
    rng = np.random.default_rng(0)
    nm = near_misses(rng, PEOPLE, PEOPLE, 3, 0.3)
    assert 0 < len(nm) <= 3 * len(PEOPLE)
    iou = polar_iou(nm, PEOPLE)
    assert np.all(iou.max(axis=1) < 0.3)
    # each overlaps some person (a near miss, not a random background window): IoU > 0 with someone
    assert np.all(iou.max(axis=1) > 0.0)
    assert np.all((nm[:, 0] >= 0) & (nm[:, 0] < 2 * math.pi))  # angles wrapped into [0, 2π)
    assert np.all(nm[:, 3] > nm[:, 2])


def test_near_misses_are_seeded_and_capped_per_positive():
    a = near_misses(np.random.default_rng(5), PEOPLE[:1], PEOPLE, 2, 0.3)
    b = near_misses(np.random.default_rng(5), PEOPLE[:1], PEOPLE, 2, 0.3)
    np.testing.assert_array_equal(a, b)
    assert len(a) <= 2
    assert len(near_misses(np.random.default_rng(5), PEOPLE, PEOPLE, 0, 0.3)) == 0
    assert len(near_misses(np.random.default_rng(5), PEOPLE, PEOPLE, 2, 0.0)) == 0  # off without an IoU limit


def test_negative_ok_rules():
    boxes = np.array([PEOPLE[1], [3.0, 0.25, 160.0, 210.0], [1.5, 0.2, 100.0, 150.0],
                      [3.0 + 0.2, 0.25, 100.0, 150.0]])  # a person, beyond its head, background, shifted 0.8 width
    iou = polar_iou(boxes, PEOPLE).max(axis=1)
    ok = negative_ok(boxes, boxes, PEOPLE, 0.3)
    np.testing.assert_array_equal(ok, iou < 0.3)
    assert not ok[0] and ok[1] and ok[2]
    # the old rule (0): nothing that touches a person
    np.testing.assert_array_equal(negative_ok(boxes, boxes, PEOPLE, 0.0), ~_overlaps(boxes, PEOPLE))


@pytest.mark.parametrize("kw", [{"negative_max_iou": 0.5}, {"negative_max_iou": -0.1}, {"near_misses": -1}])
def test_config_rejects_bad_values(kw):
    with pytest.raises(ConfigError, match="extract_features"):
        FeaturesConfig(**kw)
