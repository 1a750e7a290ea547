"""omnitrack.detect.quality with boxes clipped to the annulus: a person cut by the rim is annotated beyond the
image; the detector's box of its visible part matches it only when both are compared clipped."""

from __future__ import annotations

import numpy as np

from omnitrack.detect.quality import ap50, match
from omnitrack.io.annotations import Annotations, FrameAnnotation, PersonBox
from omnitrack.io.tables import DETECTION_DTYPE


def _ann():
    people = [PersonBox(1, 1.0, 0.3, 200.0, 900.0, 1.0), PersonBox(2, 3.0, 0.2, 100.0, 180.0, 1.0)]
    return Annotations("s", (640, 640), (319.5, 319.5), 10.0, [FrameAnnotation(0, 0.0, people)])


def _det(rows):
    d = np.zeros(len(rows), DETECTION_DTYPE)
    for k, (th, dth, rin, rout, s) in enumerate(rows):
        d[k]["frame"], d[k]["theta"], d[k]["dtheta"], d[k]["r_in"], d[k]["r_out"], d[k]["score"] = 0, th, dth, rin, rout, s
    return d


def test_clipped_matching_counts_the_visible_part_of_a_person_cut_by_the_rim():
    ann = _ann()
    det = _det([(1.0, 0.3, 200.0, 307.0, 2.0), (3.0, 0.2, 100.0, 180.0, 1.0)])
    s, tp, ign, n = match(ann, det)
    assert n == 2 and tp.tolist() == [False, True]  # unclipped: the rim person's box is 700 px long, IoU < 0.5
    s, tp, ign, n = match(ann, det, annulus=(0.0, 307.0))
    assert tp.tolist() == [True, True]
    assert ap50([(ann, det, [0], (0.0, 307.0))]) == 1.0
    assert ap50([(ann, det, [0])]) < 1.0
