"""Human-readable output of an evaluation: a terminal table, a markdown report and PNG plots (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

DET_COLUMNS = ("AP50", "AP", "precision", "recall", "F1", "LAMR", "count_MAE")
TRK_COLUMNS = ("HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDF1", "IDSW", "Frag", "MT", "ML")


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "–" if np.isnan(v) else f"{v:.3f}"
    return str(v)


def _rows(metrics: Mapping[str, Any], part: str, cols) -> list[list[str]]:
    rows = []
    for name, entry in metrics.get("sequences", {}).items():
        if part in entry:
            rows.append([name] + [_fmt(entry[part].get(c)) for c in cols])
    if part in metrics.get("overall", {}):
        rows.append(["OVERALL"] + [_fmt(metrics["overall"][part].get(c)) for c in cols])
    return rows


def format_table(metrics: Mapping[str, Any]) -> str:
    """A compact fixed-width table of detection and tracking metrics per sequence and overall, for a terminal."""
    blocks = []
    for title, part, cols in (("detection", "detection", DET_COLUMNS), ("tracking", "tracking", TRK_COLUMNS)):
        rows = _rows(metrics, part, cols)
        if not rows:
            continue
        head = ["sequence"] + list(cols)
        widths = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
        line = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
        blocks.append("\n".join([f"{title} (match: {metrics.get('match', '?')})", line(head),
                                 "  ".join("-" * w for w in widths)] + [line(r) for r in rows]))
    if metrics.get("failures"):
        blocks.append("failed sequences:\n" + "\n".join(f"  {k}: {v}" for k, v in metrics["failures"].items()))
    return "\n\n".join(blocks) if blocks else "(no metrics)"


def report_markdown(metrics: Mapping[str, Any], plots: list[str] = ()) -> str:
    """The eval/report.md text: markdown tables and links to the plots."""
    out = ["# omnitrack evaluation", "", f"Box similarity: **{metrics.get('match')}**. "
           f"IoU threshold {metrics.get('config', {}).get('iou_threshold')}, "
           f"min visibility {metrics.get('config', {}).get('min_visibility')}, "
           f"operating probability {metrics.get('config', {}).get('operating_threshold')}.", ""]
    for title, part, cols in (("Detection", "detection", DET_COLUMNS), ("Tracking", "tracking", TRK_COLUMNS)):
        rows = _rows(metrics, part, cols)
        if not rows:
            continue
        out += [f"## {title}", "", "| sequence | " + " | ".join(cols) + " |",
                "|---|" + "---:|" * len(cols)]
        out += ["| " + " | ".join(f"**{c}**" if r[0] == "OVERALL" else c for c in r) + " |" for r in rows]
        out.append("")
    if metrics.get("failures"):
        out += ["## Failed sequences", ""] + [f"- `{k}`: {v}" for k, v in metrics["failures"].items()] + [""]
    if plots:
        out += ["## Plots", ""] + [f"![{Path(p).stem}]({Path(p).name})" for p in plots] + [""]
    out += ["Definitions: AP all-point interpolated (AP = mean over IoU .5:.95); LAMR = Dollár log-average miss "
            "rate over FPPI 1e-2..1e0; CLEAR / Identity / HOTA as TrackEval (HOTA, DetA, AssA, LocA averaged over "
            "α = 0.05..0.95).", ""]
    return "\n".join(out)


def write_plots(out_dir: str | Path, metrics: Mapping[str, Any], curves: Mapping[str, Mapping[str, np.ndarray]]
                ) -> list[Path]:
    """PR curve, MR-FPPI curve and per-sequence bar chart PNGs (atomic writes); returns the written paths."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from ..workspace import atomic_path

    out_dir = Path(out_dir)
    written: list[Path] = []

    def save(fig, name):
        p = out_dir / name
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=100, format="png")
        plt.close(fig)
        written.append(p)

    seq_curves = {k: v for k, v in curves.items() if k != "overall"}
    if curves:
        fig, ax = plt.subplots(figsize=(5, 4))
        for name, c in seq_curves.items():
            if len(c["recall"]) and not np.isnan(c["recall"]).all():
                ax.plot(c["recall"], c["precision"], lw=1, alpha=0.6, label=name)
        if "overall" in curves and len(curves["overall"]["recall"]):
            c = curves["overall"]
            ap = metrics.get("overall", {}).get("detection", {}).get("AP50")
            ax.plot(c["recall"], c["precision"], "k", lw=2, label=f"overall (AP50 {_fmt(ap)})")
        ax.set(xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02), title="precision-recall")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="lower left")
        save(fig, "pr_curve.png")

        fig, ax = plt.subplots(figsize=(5, 4))
        for name, c in list(seq_curves.items()) + ([("overall", curves["overall"])] if "overall" in curves else []):
            f, mr = np.asarray(c["fppi"]), np.asarray(c["miss_rate"])
            ok = (f > 0) & np.isfinite(mr)
            if ok.any():
                kw = {"color": "k", "lw": 2} if name == "overall" else {"lw": 1, "alpha": 0.6}
                ax.loglog(f[ok], np.maximum(mr[ok], 1e-3), label=name, **kw)
        cfg = metrics.get("config", {})
        for x in (cfg.get("fppi_min", 1e-2), cfg.get("fppi_max", 1.0)):
            ax.axvline(x, color="0.6", ls=":", lw=1)
        lamr = metrics.get("overall", {}).get("detection", {}).get("LAMR")
        ax.set(xlabel="false positives per frame", ylabel="miss rate", ylim=(1e-3, 1.05),
               title=f"miss rate vs FPPI (LAMR {_fmt(lamr)})")
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="lower left")
        save(fig, "mr_fppi.png")

    names = list(metrics.get("sequences", {}))
    bars = [("detection", "AP50"), ("tracking", "HOTA"), ("tracking", "MOTA"), ("tracking", "IDF1")]
    bars = [(p, k) for p, k in bars if any(p in metrics["sequences"][n] for n in names)]
    if names and bars:
        fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(names) + 2), 4))
        x = np.arange(len(names))
        w = 0.8 / len(bars)
        for i, (part, key) in enumerate(bars):
            vals = [metrics["sequences"][n].get(part, {}).get(key) for n in names]
            vals = [np.nan if v is None else v for v in vals]
            ax.bar(x + (i - (len(bars) - 1) / 2) * w, vals, w, label=key)
        ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
        ax.set(ylim=(min(0.0, np.nanmin([metrics["sequences"][n].get(p, {}).get(k) or 0 for n in names
                                          for p, k in bars])), 1.0), title="per sequence")
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
        fig.tight_layout()
        save(fig, "per_sequence.png")
    return written
