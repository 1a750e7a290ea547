"""``omnitrack extract-features DATASET`` → ``features/<name>.npz`` + ``features/<name>.spec.json``."""

from __future__ import annotations

import logging
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..errors import BatchError, InputDataError
from ..workspace import Manifest, digest_file, digest_obj, header, save_npz, write_json

log = logging.getLogger("omnitrack.extract_features")

STAGE = "extract_features"

GEOMETRY_FIELDS = ("cells_radial", "cells_angular", "ring_px", "angle_px", "context_radial", "context_angular")
# descriptor settings stored in the spec of HOG-type RAM descriptors only (config field → spec field)
RAM_HOG_FIELDS = {"colour_gradients": "colour", "min_gradient": "min_gradient"}
SIZE_FIELDS = ("person_height_m", "person_width_m", "min_person_px", "min_person_visible", "near_axis")


def descriptor_spec(descriptor: str, fc):
    """The descriptor spec of config section ``fc`` (``cfg.extract_features``) for ``descriptor``."""
    from ..features.descriptors import RAM_DESCRIPTORS, DescriptorSpec

    kw = {k: getattr(fc, k) for k in GEOMETRY_FIELDS}
    kw["smooth"] = float(fc.smooth_px)  # every descriptor, the unwrap baseline too
    if descriptor in ("ram-hog", "ram-gradcode"):
        return DescriptorSpec.make(descriptor, **kw, **{v: getattr(fc, k) for k, v in RAM_HOG_FIELDS.items()})
    if descriptor in RAM_DESCRIPTORS:
        return DescriptorSpec.make(descriptor, **kw)
    # the unwrap baseline shares the lattice rings, the context margins and the sample sets
    return DescriptorSpec(descriptor=descriptor, **kw)


def sampling_params(cfg, width_jitter: float = 0.0) -> dict:
    """Sampling parameters stored with the features and the model (the size geometry travels with the model so
    detect scans with what it was trained on). ``width_jitter``: extra independent jitter of positives' angular
    width, ± this fraction (log-uniform; not yet a config field)."""
    from ..detect.scan import scan_settings

    fc = cfg.extract_features
    return {"min_visibility": fc.min_visibility, "jitter": fc.jitter, "polarity_flip": fc.polarity_flip,
            "negatives_per_frame": fc.negatives_per_frame, "frame_step": fc.frame_step,
            "augment_copies": int(fc.augment_copies) if fc.augment else 0,
            "augment_negatives": float(fc.augment_negatives),
            "negative_max_iou": float(fc.negative_max_iou), "near_misses": int(fc.near_misses),
            **{k: getattr(fc, k) for k in SIZE_FIELDS}, "width_jitter": float(width_jitter),
            "angular_factors": list(scan_settings(cfg.detect)["angular_factors"]),  # hard negatives are mined with detect's scan
            "scale_steps": cfg.detect.scale_steps, "scale_step": cfg.detect.scale_step,
            "radial_stride": cfg.detect.radial_stride, "angular_stride": cfg.detect.angular_stride}


def box_correction(seqs, p) -> dict:
    """How annotated boxes relate to the cylinder person model of the cameras: the median ratios of their radial
    length and angular width (a one-parameter-each box regression, learnt from the training annotations and
    carried by the model to the scan)."""
    from ..features.sampling import size_ratios

    rs = []
    for s in seqs:
        try:
            rs.append(size_ratios(s, p))
        except Exception as exc:  # noqa: BLE001 - a bad sequence is reported by the extraction itself
            log.debug("%s: no size ratios (%s)", s["name"], exc)
    r = np.concatenate(rs) if rs else np.zeros((0, 2))
    r = r[np.all(np.isfinite(r), axis=1)]
    if len(r) < 10:
        return {"height": 1.0, "dtheta": 1.0, "n": int(len(r))}
    med = np.median(r, axis=0)
    return {"height": float(med[0]), "dtheta": float(med[1]), "n": int(len(r))}


def radial_correction(seqs, p) -> dict | None:
    """The radius-dependent box correction (``omnitrack.features.sizes.SizeCorrection``) fitted on the training
    sequences' well-visible annotated boxes against the cameras' person-size model, per mount; None when no
    sequence gives a sample."""
    from ..features.sampling import size_samples
    from ..features.sizes import SizeCorrection

    by_mount: dict[str, tuple[list, list]] = {}
    for s in seqs:
        try:
            mount, u, r = size_samples(s, p)
        except Exception as exc:  # noqa: BLE001 - a bad sequence is reported by the extraction itself
            log.debug("%s: no size samples (%s)", s["name"], exc)
            continue
        us, rs = by_mount.setdefault(mount, ([], []))
        us.append(u)
        rs.append(r)
    if not by_mount:
        return None
    corr = SizeCorrection.fit({m: (np.concatenate(u), np.concatenate(r)) for m, (u, r) in by_mount.items()})
    for m, c in corr.mounts.items():
        log.info("size correction (%s, %d boxes): height x%s, width x%s over u %s", m, c["n"],
                 np.round(np.exp(np.polyval(c["height"], np.linspace(*c["u_range"], 3))), 2),
                 np.round(np.exp(np.polyval(c["dtheta"], np.linspace(*c["u_range"], 3))), 2),
                 np.round(c["u_range"], 2))
    return corr.to_dict() if corr.mounts else None


def _job(args):
    from ..features.sampling import extract_sequence

    seq, spec_d, p, seed = args
    try:
        return seq["name"], extract_sequence(seq, spec_d, p, seed), None
    except Exception as exc:  # noqa: BLE001 - reported per sequence
        from ..errors import OmnitrackError

        if not isinstance(exc, OmnitrackError):
            raise
        return seq["name"], None, str(exc)


def run(ws, cfg, dataset, force: bool = False, jobs: int = 1, progress: bool = True,
        width_jitter: float | None = None) -> Path:
    from ..features.dataset import read_dataset
    from ..features.sampling import seq_dict

    fc = cfg.extract_features
    name = fc.name or fc.descriptor
    dataset = Path(dataset).resolve()
    refs = read_dataset(dataset, split="train")
    refs = [r for r in refs if r.annotations is not None]
    if not refs:
        raise InputDataError(f"dataset {dataset} has no annotated training sequences; give a dataset made by "
                             f"omnitrack synth (its train split) or with annotations/<seq>.json")
    spec = descriptor_spec(fc.descriptor, fc)
    p = sampling_params(cfg, cfg.extract_features.width_jitter if width_jitter is None else width_jitter)
    seqs = [seq_dict(r) for r in refs]
    p["size_correction"] = fc.size_correction
    p["box_correction"] = box_correction(seqs, p) if fc.size_correction != "off" else None
    p["radial_correction"] = radial_correction(seqs, p) if fc.size_correction == "radial" else None
    out = ws.features(name)
    spec_path = ws.features_spec(name)
    inputs = {s["name"]: digest_obj([digest_file(s["annotations"]), digest_file(s["camera"]) if s["camera"] else None,
                                     s["source"]]) for s in seqs}
    key = Manifest.make_key(inputs, {"section": asdict(fc), "spec": spec.to_dict(), "params": p},
                            {"features": 1, "spec": 1})
    man = ws.manifest()
    if not force and man.is_current(STAGE, name, key, [out, spec_path]):
        log.info("features %s up to date", name)
        return out
    seed_seq = np.random.SeedSequence(fc.seed)
    seeds = [int(s.generate_state(1)[0]) for s in seed_seq.spawn(len(seqs))]
    tasks = [(s, spec.to_dict(), p, sd) for s, sd in zip(seqs, seeds)]
    results: dict[str, dict] = {}
    failures: dict[str, str] = {}
    bar = _bar(len(tasks), f"extract-features {name}", progress)
    if jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            for nm, res, err in ex.map(_job, tasks):
                (failures.__setitem__(nm, err) if err else results.__setitem__(nm, res))
                bar.update()
    else:
        for t in tasks:
            nm, res, err = _job(t)
            (failures.__setitem__(nm, err) if err else results.__setitem__(nm, res))
            bar.update()
    bar.close()
    for nm, err in failures.items():
        log.error("%s: %s", nm, err)
    ok = [s for s in seqs if s["name"] in results]
    if not ok:
        raise BatchError(f"extract-features: every sequence failed ({'; '.join(failures.values())})", failures)
    X = np.concatenate([results[s["name"]]["X"] for s in ok])
    arrays = {"X": X.astype(np.float32), "y": np.concatenate([results[s["name"]]["y"] for s in ok]),
              "kind": np.concatenate([results[s["name"]]["kind"] for s in ok]),
              "frame": np.concatenate([results[s["name"]]["frame"] for s in ok]),
              "box": np.concatenate([results[s["name"]]["box"] for s in ok]),
              "seq": np.concatenate([np.full(len(results[s["name"]]["y"]), i, np.int16) for i, s in enumerate(ok)])}
    npos, nneg = int((arrays["y"] > 0).sum()), int((arrays["y"] < 0).sum())
    meta = {"name": name, "descriptor": spec.descriptor, "dim": int(X.shape[1]), "n_pos": npos, "n_neg": nneg}
    save_npz(out, "omnitrack-features", meta, **arrays)
    spec_doc = {**header("omnitrack-feature-spec"), "name": name, "descriptor": spec.to_dict(),
                "spec_digest": digest_obj(spec.to_dict()), "dim": int(X.shape[1]), "params": p,
                "dataset": str(dataset), "sequences": ok,
                "sizes": {s["name"]: results[s["name"]]["sizes"] for s in ok},
                "counts": {"positives": npos, "negatives": nneg}, "seed": fc.seed,
                "polarity_flip": ("applied to thermal positives" if spec.descriptor == "unwrap-hog" and fc.polarity_flip
                                  else "not needed: the descriptor is polarity-invariant (unsigned orientations / "
                                       "absolute Haar responses)" if fc.polarity_flip else "off"),
                "failed": failures}
    write_json(spec_path, spec_doc)
    man.record(STAGE, name, key, status="done", positives=npos, negatives=nneg)
    log.info("features %s: %d positives, %d negatives, %d dims", name, npos, nneg, X.shape[1])
    if failures:
        raise BatchError(f"extract-features: {len(failures)} sequence(s) failed: "
                         + "; ".join(f"{k}: {v}" for k, v in failures.items()), failures)
    return out


class _bar:
    def __init__(self, total, label, enabled):
        self.total, self.label, self.enabled, self.n = total, label, enabled, 0

    def update(self, k=1):
        self.n += k
        if self.enabled:
            import sys

            sys.stderr.write(f"\r{self.label}: {self.n}/{self.total}")
            sys.stderr.flush()

    def close(self):
        if self.enabled:
            import sys

            sys.stderr.write("\n")
