"""Camera models behind one interface (:class:`CameraModel`): ``mei`` (unified sphere, OpenCV omnidir),
``scaramuzza`` (OCamCalib polynomial) and ``annulus`` (centre + ring only, empirical person size).

``load(path)`` / ``from_dict(obj)`` read camera.yaml (format ``omnitrack-camera``) with strict validation; each
camera has ``save(path)``. Conventions (pixel and camera frames, mount) are documented in :mod:`.base`.

Submodules that need cv2 import it inside their functions, so importing this package stays light.
"""

from __future__ import annotations

import os
from typing import Any, Mapping

from ..errors import ArtefactError
from ..workspace import check_header, read_yaml
from .annulus import AnnulusCamera
from .base import FORMAT, MODELS, TOP_KEYS, CameraModel, _where, check_keys
from .mei import MeiCamera, load_opencv_yaml, save_opencv_yaml
from .neighbourhood import NeighbourhoodMap, person_polar_box, stretch
from .presets import get_preset
from .scaramuzza import (ScaramuzzaCamera, find_invpol, from_ocam_matlab, load_ocamcalib_txt, load_ocamcalib_yaml,
                         save_ocamcalib_txt)

_CLASSES = {"mei": MeiCamera, "scaramuzza": ScaramuzzaCamera, "annulus": AnnulusCamera}


def from_dict(obj: Mapping[str, Any], where: str | os.PathLike | None = None) -> CameraModel:
    """Validate a camera.yaml mapping and build its camera. Raises ArtefactError naming the key, value and fix."""
    check_header(obj, FORMAT, where)
    check_keys("", obj, TOP_KEYS, where, required=("model", "image_size", "centre", "annulus", "params"))
    model = obj["model"]
    if model not in _CLASSES:
        raise ArtefactError(f"{_where(where)}model = {model!r} is not one of {', '.join(MODELS)}; fix model")
    params = obj["params"]
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise ArtefactError(f"{_where(where)}params must be a mapping of the {model} parameters, got "
                            f"{type(params).__name__}")
    common = dict(image_size=obj["image_size"], centre=obj["centre"], annulus=obj["annulus"],
                  mount=obj.get("mount", "ceiling"), height_m=obj.get("height_m"),
                  calibration=obj.get("calibration"))
    return _CLASSES[model]._from_params(common, params, where=where)


def load(path: str | os.PathLike) -> CameraModel:
    """Read camera.yaml → the camera (dispatching on ``model``)."""
    return from_dict(read_yaml(path, FORMAT), where=str(path))


__all__ = ["CameraModel", "MeiCamera", "ScaramuzzaCamera", "AnnulusCamera", "NeighbourhoodMap", "load",
           "from_dict", "get_preset", "person_polar_box", "stretch", "load_opencv_yaml", "save_opencv_yaml",
           "load_ocamcalib_txt", "save_ocamcalib_txt", "load_ocamcalib_yaml", "from_ocam_matlab", "find_invpol"]
