"""Calibration artefacts: ``report.json`` (format ``omnitrack-calibration-report``), corner/reprojection overlays
and the per-view error plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...workspace import atomic_path, header, write_json

FORMAT = "omnitrack-calibration-report"


def fit_summary(fit) -> dict:
    e = fit.solution.err
    d = {"model": fit.model, "rms_px": fit.rms, "mean_px": float(np.mean(e)), "max_px": float(np.max(e)),
         "n_points": int(len(e)), "n_outliers": int((~fit.solution.inliers).sum()),
         "parameters": {n: {"value": float(v), "std": (float(s) if np.isfinite(s) else None)}
                        for n, v, s in zip(fit.param_names, fit.param_values, fit.param_std)},
         "views": fit.per_view()}
    if fit.heldout_rms is not None:
        d["heldout_rms_px"] = float(fit.heldout_rms)
    d.update(fit.extra)
    return d


def build_report(chosen, fits: dict, failed: dict[str, str], image_size, source: str, loss: str,
                 methods: dict[str, str] | None = None) -> dict:
    views = []
    used = {v.image for v in chosen.views}
    for pv in chosen.per_view():
        views.append({"image": pv["image"], "found": True, "detector": (methods or {}).get(pv["image"]),
                      "rms_px": pv["rms_px"], "mean_px": pv["mean_px"], "max_px": pv["max_px"],
                      "n_points": pv["n_points"], "n_outliers": pv["n_outliers"]})
    for name, why in failed.items():
        if name not in used:
            views.append({"image": name, "found": False, "reason": why})
    e = chosen.solution.err
    return {**header(FORMAT), "source": source, "image_size": list(image_size), "model": chosen.model,
            "robust_loss": loss, "rms_px": chosen.rms, "mean_px": float(np.mean(e)), "max_px": float(np.max(e)),
            "n_views_used": len(chosen.views), "n_views_failed": len([v for v in views if not v["found"]]),
            "views": views, "fits": {k: fit_summary(f) for k, f in fits.items()},
            "selection": (f"lowest held-out RMS ({chosen.extra.get('heldout_protocol', 'leave-one-view-out')})"
                          if len(fits) > 1 else "requested model")}


def save_report(path, report: dict) -> Path:
    return write_json(path, report)


def write_overlays(folder: Path, fit, images: dict[str, Path] | None, image_size) -> list[Path]:
    """One PNG per view: detected corners (green circles) and the model's reprojections (red crosses); without
    the source image (``--corners`` input) a grey canvas of the image size is used."""
    import cv2

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    w, h = image_size
    for v, view in enumerate(fit.views):
        src = (images or {}).get(view.image)
        img = cv2.imread(str(src), cv2.IMREAD_COLOR) if src is not None else None
        if img is None:
            img = np.full((h, w, 3), 96, np.uint8)
        proj = fit.project_view(v)
        for (u, vv) in view.image_points:
            cv2.circle(img, (int(round(u)), int(round(vv))), 4, (0, 255, 0), 1, cv2.LINE_AA)
        for (u, vv) in proj:
            if np.isfinite(u) and np.isfinite(vv):
                cv2.drawMarker(img, (int(round(u)), int(round(vv))), (0, 0, 255), cv2.MARKER_CROSS, 6, 1)
        e = fit.solution.err[fit.data.view == v]
        cv2.putText(img, f"{view.image}: rms {np.sqrt(np.mean(e ** 2)):.3f} px, max {e.max():.3f} px", (10, 25),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
        p = folder / f"{Path(view.image).stem}.png"
        with atomic_path(p) as tmp:
            cv2.imwrite(str(tmp), img)
        out.append(p)
    return out


def write_error_plot(path: Path, fits: dict) -> Path:
    """Bar chart of the per-view RMS (and held-out RMS when known) of every fitted model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(fits.values()))
    names = [v.image for v in first.views]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(names) + 2), 4))
    width = 0.8 / max(1, len(fits))
    for i, (k, f) in enumerate(fits.items()):
        pv = f.per_view()
        ax.bar(x + i * width, [p["rms_px"] for p in pv], width, label=f"{k} (rms {f.rms:.3f} px)")
        if f.heldout_per_view is not None:
            ax.plot(x + i * width, f.heldout_per_view, "k.", ms=6)
    ax.set_xticks(x + 0.4 - width / 2)
    ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("reprojection RMS per view (px)")
    ax.set_title("per-view error (dots: held out)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
    return Path(path)
