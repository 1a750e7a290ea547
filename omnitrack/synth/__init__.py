"""Synthetic catadioptric / fisheye scenes with exact ground truth — omnitrack's embedded default data.

Ray casting through any :class:`omnitrack.camera.CameraModel` (one ray per pixel from ``unproject``) into a
procedurally textured room with clutter and articulated walking people; visible and thermal (incl. switched
polarity) modalities; exact per-frame polar boxes, rotated boxes, visibility and world positions; checkerboard
calibration sets. Modules:

- :mod:`.people` bodies, gait and paths · :mod:`.scene` rooms, clutter, packing for the kernel ·
  :mod:`.appearance` per-sequence look and the image finish · :mod:`.render` ray tables and ground-truth geometry ·
  :mod:`.sequence` one sequence (a pure function of its spec) · :mod:`.boards` checkerboards ·
  :mod:`.dataset` presets, dataset layout, ``--jobs``, contact sheet.

Heavy imports (numba, cv2) happen when these submodules are imported, not on ``import omnitrack.synth``.
"""

from __future__ import annotations

__all__ = ["build_dataset", "contact_sheet", "make_specs", "PRESETS"]


def __getattr__(name):
    if name in __all__:
        from . import dataset

        return getattr(dataset, name)
    raise AttributeError(name)
