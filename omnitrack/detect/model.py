"""Loading a trained detector (``models/<name>/`` or the default model shipped in the package) and building the
per-camera detector for a method."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import ArtefactError, MissingArtefactError
from ..workspace import digest_file, digest_obj, read_json
from .svm import LinearModel

DEFAULT_MODEL_DIR = Path(__file__).resolve().parents[1] / "data" / "default_model"


@dataclass
class Detector:
    """A model folder's SVM and the spec of the features it was trained on."""

    path: Path
    model: LinearModel
    spec_doc: dict
    digest: str
    contour: object = None  # the contour stage (omnitrack.detect.contour.ContourModel) when the model has one
    boxreg: object = None  # the box regression (omnitrack.detect.boxreg.BoxRegressor) when the model has one

    @property
    def method(self) -> str:
        return self.spec_doc["method"]

    @classmethod
    def load(cls, path) -> "Detector":
        path = Path(path)
        svm, spec = path / "svm.npz", path / "spec.json"
        for p in (svm, spec):
            if not p.exists():
                raise MissingArtefactError(f"model file {p} not found; train one with omnitrack train-svm or give "
                                           f"--model a folder with svm.npz and spec.json")
        doc = read_json(spec, "omnitrack-model-spec")
        model = LinearModel.load(svm)
        fs = doc.get("feature_spec")
        if not isinstance(fs, dict):
            raise ArtefactError(f"{spec}: no feature_spec; retrain the model with omnitrack train-svm")
        want = digest_obj(fs)
        if doc.get("spec_digest") != want or model.meta.get("spec_digest") != want:
            raise ArtefactError(f"{path}: the model's feature spec does not match its SVM (spec digest "
                                f"{model.meta.get('spec_digest')} vs {want}); retrain with omnitrack train-svm")
        if model.blended and (fs.get("descriptor") not in ("ram-hog", "ram-haar", "ram-gradcode")
                              or len(model.w) % 2):
            raise ArtefactError(f"{path}: a view-blended SVM needs a RAM descriptor and an even weight count, got "
                                f"{fs.get('descriptor')} with {len(model.w)} weights; retrain with omnitrack train-svm")
        if int(doc.get("dim", -1)) != model.dim:
            raise ArtefactError(f"{path}: SVM has {len(model.w)} weights but the feature spec gives "
                                f"{doc.get('dim')} dimensions; retrain with omnitrack train-svm")
        if fs.get("descriptor") in ("ram-hog", "ram-haar", "ram-gradcode"):
            from ..features.descriptors import DescriptorSpec

            dim = DescriptorSpec.from_dict(fs).dim
            if dim != model.dim:
                raise ArtefactError(f"{path}: feature spec {fs.get('descriptor')} "
                                    f"{fs.get('cells_radial')}x{fs.get('cells_angular')} cells gives {dim} "
                                    f"dimensions but the SVM scores {model.dim}; retrain with omnitrack train-svm")
        parts = [digest_file(svm), digest_file(spec)]
        contour = None
        cpath = path / "contour.npz"
        if cpath.exists():
            from .contour import ContourModel

            contour = ContourModel.load(cpath)
            parts.append(digest_file(cpath))
        boxreg = None
        bpath = path / "boxreg.npz"
        if bpath.exists():
            from .boxreg import BoxRegressor

            boxreg = BoxRegressor.load(bpath)
            if boxreg.spec_digest != want or boxreg.dim != model.dim:
                raise ArtefactError(f"{bpath}: the box regression was fitted on other features (spec digest "
                                    f"{boxreg.spec_digest}, {boxreg.dim} dimensions) than the SVM ({want}, "
                                    f"{model.dim}); retrain with omnitrack train-svm")
            parts.append(digest_file(bpath))
        return cls(path, model, doc, digest_obj(parts), contour, boxreg)

    def posterior(self, extractor, S, boxes):
        """``(K,)`` Platt posterior of person polar boxes on integral histogram ``S`` (see :func:`posterior`)."""
        return posterior(self, extractor, S, boxes)


def resolve_model(ws, model: str, method: str) -> Path:
    """``detect.model``: empty → the workspace's ``models/<method>/`` if trained, else the shipped default (when
    it is of that method); a name → ``models/<name>/``; otherwise a folder path."""
    if model:
        p = ws.model_dir(model)
        if (p / "svm.npz").exists():
            return p
        p = Path(model)
        if p.is_dir():
            return p
        raise MissingArtefactError(f"model {model!r} not found (neither {ws.model_dir(model)} nor a folder); train it "
                                   f"with omnitrack train-svm --name {model}")
    p = ws.model_dir(method)
    if (p / "svm.npz").exists():
        return p
    if (DEFAULT_MODEL_DIR / "spec.json").exists():
        doc = read_json(DEFAULT_MODEL_DIR / "spec.json", "omnitrack-model-spec")
        if doc.get("method") == method:
            return DEFAULT_MODEL_DIR
    raise MissingArtefactError(f"no {method} model: the shipped default is ram-hog; train one with "
                               f"omnitrack extract-features DATASET --descriptor {method} && omnitrack train-svm")


def size_params(det: Detector) -> dict:
    """The person-size geometry a model was trained with (``person_height_m``, ``person_width_m``,
    ``min_person_px``), read from its stored parameters so an old model keeps scanning with its own geometry
    whatever the current config says. A model from before these were stored gets the config section's defaults
    (``omnitrack.config.features``), which is what it was trained with."""
    from dataclasses import fields

    from ..config.features import FeaturesConfig

    params = det.spec_doc.get("params") or {}
    defaults = {f.name: f.default for f in fields(FeaturesConfig)}
    return {k: float(params.get(k, defaults[k])) for k in ("person_height_m", "person_width_m", "min_person_px")}


def build(det: Detector, cam, dcfg, *, scan: dict | None = None, contour: bool | None = None):
    """The per-camera scanner of a loaded model on camera ``cam`` with the detect config section. The descriptor
    geometry (cells, lattice, context) and the person-size model come from the model's stored spec, never from the
    current config. ``scan`` overrides the detect config's scan fields (``omnitrack.detect.scan.SCAN_FIELDS``).
    A model with a contour stage is wrapped in :class:`omnitrack.detect.contour.ContourVerifier` (the scan runs
    at its floor, the combined posterior is thresholded) unless ``contour`` (default: ``dcfg.contour``) is off."""
    use = bool(getattr(dcfg, "contour", True)) if contour is None else bool(contour)
    if use and det.contour is not None:
        import dataclasses

        from .contour import ContourVerifier

        floor = float(getattr(dcfg, "floor_prob", 0.01))
        inner = build(det, cam, dataclasses.replace(dcfg, threshold=min(floor, float(dcfg.threshold))), scan=scan,
                      contour=False)
        return ContourVerifier(inner, det.contour, cam.centre, getattr(cam, "mount", "ceiling") == "floor",
                               float(dcfg.threshold))
    from ..features.descriptors import DescriptorSpec
    from ..features.sampling import make_extractor
    from ..features.sizes import SizeModel
    from .scan import RamDetector, scan_settings

    sc = {**scan_settings(dcfg), **(scan or {})}
    fs = DescriptorSpec.from_dict(det.spec_doc["feature_spec"])
    from ..features.sampling import correction_of, min_visible_of, near_axis_of

    sp = size_params(det)
    params = det.spec_doc.get("params") or {}
    sizes = SizeModel.from_camera(cam, sp["person_height_m"], sp["person_width_m"], sp["min_person_px"],
                                  min_visible=min_visible_of(params), near_axis=near_axis_of(params))
    sizes = sizes.corrected(correction_of(params), cam)
    ex = make_extractor(fs, cam, sizes, dcfg.scale_steps, dcfg.scale_step)
    if fs.descriptor == "unwrap-hog":
        from ..features.unwrap import UnwrapDetector

        if ex.hog.getDescriptorSize() != len(det.model.w):
            raise ArtefactError(f"{det.path}: unwrap-hog model has {len(det.model.w)} weights, the HOG window gives "
                                f"{ex.hog.getDescriptorSize()}; retrain")
        return UnwrapDetector(ex, det.model, scale_step=dcfg.scale_step, threshold=dcfg.threshold,
                              nms_iou=dcfg.nms_iou)
    return RamDetector(ex, det.model, scale_steps=dcfg.scale_steps, scale_step=dcfg.scale_step,
                       radial_stride=dcfg.radial_stride, angular_stride=dcfg.angular_stride,
                       threshold=dcfg.threshold, nms_iou=dcfg.nms_iou, aspects=sc["angular_factors"],
                       refine_iou=sc["refine_iou"], cascade=bool(sc["cascade"]),
                       width_search=tuple(sc["width_search"]), shift_search=tuple(sc["shift_search"]),
                       boxreg=det.boxreg if bool(getattr(dcfg, "box_regression", True)) else None,
                       regressed_weight=float(getattr(dcfg, "regressed_weight", 0.5)),
                       **_suppression_settings(dcfg, scan))


def _suppression_settings(dcfg, scan: dict | None) -> dict:
    """``floor_prob`` / ``contain_frac`` / ``radial_dup_frac`` / ``radial_margin`` / ``radial_search`` /
    ``height_search`` of the RAM detector from ``scan`` or the detect config when either
    carries them (requested as detect config fields); otherwise the detector's own defaults."""
    out = {}
    for k in ("floor_prob", "contain_frac", "radial_dup_frac", "radial_margin"):
        v = (scan or {}).get(k, getattr(dcfg, k, None))
        if v is not None:
            out[k] = float(v)
    for k in ("radial_search", "height_search"):
        v = (scan or {}).get(k, getattr(dcfg, k, None))
        if v is not None:
            out[k] = tuple(float(x) for x in v)
    return out


def posterior(det: Detector, extractor, S, boxes):
    """Platt posterior P(person | window) (K,) of the person polar boxes ``boxes (K, 4)`` on a frame's integral
    histogram ``S`` (``extractor.integral(gray)``); the tracker's appearance likelihood."""
    import numpy as np

    boxes = np.asarray(boxes, float).reshape(-1, 4)
    X = extractor.describe(S, boxes)
    return det.model.prob(det.model.decision(X, boxes))
