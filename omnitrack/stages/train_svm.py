"""``omnitrack train-svm`` → ``models/<name>/svm.npz`` + ``models/<name>/spec.json``."""

from __future__ import annotations

import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..errors import InputDataError
from ..workspace import Manifest, digest_file, header, load_npz, read_json, write_json

log = logging.getLogger("omnitrack.train_svm")

STAGE = "train_svm"


def miner(spec_doc: dict):
    """``mine(w, b, cap)`` over the training sequences recorded in the feature spec (person-free regions)."""
    from ..features.sampling import mine_sequence

    seqs = spec_doc["sequences"]
    missing = [s["name"] for s in seqs if not Path(s["source"]).exists()]
    if missing:
        raise InputDataError(f"hard-negative mining needs the training frames, but {', '.join(missing)} are gone "
                             f"from {spec_doc['dataset']}; restore the dataset or set train_svm.hard_negative_rounds: 0")

    def mine(w, b, cap):
        fs, Xs = [], []
        per = max(1, int(np.ceil(cap / len(seqs))) * 2)
        for s in seqs:
            f, X = mine_sequence(s, spec_doc["descriptor"], spec_doc["params"], w, b, per)
            fs.append(f)
            Xs.append(X)
        f = np.concatenate(fs)
        X = np.concatenate(Xs)
        top = np.argsort(-f)[:cap]
        log.info("mined %d hard negatives (of %d candidates)", len(top), len(f))
        return X[top]

    return mine


def run(ws, cfg, features: str | None = None, force: bool = False, progress: bool = True) -> Path:
    from ..detect.svm import train

    sc = cfg.train_svm
    fname = features or cfg.extract_features.name or cfg.extract_features.descriptor
    fpath = ws.require(ws.features(fname), f"features {fname!r}",
                       f"run omnitrack extract-features DATASET{'' if features is None else ' --name ' + fname} first")
    spath = ws.require(ws.features_spec(fname), f"feature spec of {fname!r}", "re-run omnitrack extract-features")
    name = sc.name or fname
    mdir = ws.model_dir(name)
    out, mspec = mdir / "svm.npz", mdir / "spec.json"
    key = Manifest.make_key({"features": digest_file(fpath), "spec": digest_file(spath)}, asdict(sc), {"svm": 1})
    man = ws.manifest()
    if not force and man.is_current(STAGE, name, key, [out, mspec]):
        log.info("model %s up to date", name)
        return mdir
    spec_doc = read_json(spath, "omnitrack-feature-spec")
    meta, arr = load_npz(fpath, "omnitrack-features")
    X, y = arr["X"], arr["y"]
    if X.ndim != 2 or len(X) != len(y):
        raise InputDataError(f"{fpath}: X {X.shape} and y {y.shape} do not match; re-run extract-features")
    mine = miner(spec_doc) if sc.hard_negative_rounds > 0 else None
    model, report = train(X, y, c_grid=sc.c_grid, cv_folds=sc.cv_folds,
                          hard_negative_rounds=sc.hard_negative_rounds,
                          hard_negatives_per_round=sc.hard_negatives_per_round, platt_holdout=sc.platt_holdout,
                          seed=sc.seed, mine=mine)
    from .. import __version__

    model.meta = {"name": name, "descriptor": spec_doc["descriptor"]["descriptor"],
                  "spec_digest": spec_doc["spec_digest"], "dim": int(X.shape[1])}
    cascade = None
    fs = spec_doc["descriptor"]
    if fs.get("descriptor") in ("ram-hog", "ram-gradcode"):
        from ..detect.scan import calibrate_cascade
        from ..features.descriptors import DescriptorSpec

        # early rejection at detect time, its threshold from the held-out positives the SVM never saw
        ho = report["holdout_mask"]
        yy = np.asarray(y)
        cascade = calibrate_cascade(model.w, model.b, DescriptorSpec.from_dict(fs), X[ho & (yy > 0)],
                                    X_neg=X[yy < 0])
        model.meta["cascade"] = cascade
    model.save(out)
    doc = {**header("omnitrack-model-spec"), "name": name, "method": spec_doc["descriptor"]["descriptor"],
           "feature_spec": spec_doc["descriptor"], "spec_digest": spec_doc["spec_digest"], "dim": int(X.shape[1]),
           "features": fname, "params": spec_doc["params"], "dataset": spec_doc["dataset"],
           "C": report["C"], "cv_ap": report["cv_ap"], "holdout_ap": report["holdout_ap"],
           "rounds": report["rounds"], "platt": report["platt"], "holdout": report["holdout"], "cascade": cascade,
           "train_svm": asdict(sc), "versions": {"omnitrack": __version__, "sklearn": _sk_version()}}
    write_json(mspec, doc)
    man.record(STAGE, name, key, status="done", C=report["C"], cv_ap=report["cv_ap"])
    log.info("model %s: C=%g, CV AP %.4f, held-out AP %.4f", name, report["C"], report["cv_ap"],
             report["holdout_ap"])
    return mdir


def _sk_version() -> str:
    import sklearn

    return sklearn.__version__
