"""Evaluation: box similarity and matching, detection metrics (AP, MR-FPPI, counts), tracking metrics
(CLEAR MOT, IDF1, HOTA with TrackEval's definitions), dataset-level scoring and reports."""
