"""The ``omnitrack`` command line: thin subcommands over ``omnitrack.stages``; the one place errors become exit codes.

Exit codes (DESIGN §5): 0 success (also "up to date, skipped") · 1 input data or artefact problem, or some
sequences failed (the others still complete) · 2 usage or config error · 3 ``evaluate --fail-under`` not met.

Importing this module must stay cheap: no numba, cv2, scipy, sklearn or matplotlib here. Stage modules are imported
inside the command bodies.
"""

from __future__ import annotations

import importlib
import logging
import sys
import time
from pathlib import Path

import click

from . import __version__
from .errors import EXIT_DATA, EXIT_USAGE, OmnitrackError, UsageError

log = logging.getLogger("omnitrack")

_ISSUE_OF_STAGE = {"calibrate": 4, "extract_features": 5, "train_svm": 5, "detect": 5, "track": 6, "evaluate": 6,
                   "synth": 3}


class _Ctx:
    def __init__(self, workspace: Path, config: Path | None, verbosity: int):
        self.workspace_root = workspace
        self.config_path = config
        self.verbosity = verbosity

    @property
    def progress(self) -> bool:
        return self.verbosity >= 0 and sys.stderr.isatty()

    def workspace(self, create: bool = True):
        from .workspace import Workspace

        ws = Workspace(self.workspace_root)
        return ws.ensure() if create else ws

    def config(self, ws=None):
        from . import config as _config

        path = self.config_path
        if path is None and ws is not None:
            path = ws.config
        elif path is not None and not Path(path).exists():
            raise UsageError(f"config file {path} not found; give an existing YAML file or drop --config")
        return _config.load(path)


def _setup_logging(verbosity: int, logfile: Path | None = None) -> None:
    level = logging.DEBUG if verbosity > 0 else logging.WARNING if verbosity < 0 else logging.INFO
    root = logging.getLogger("omnitrack")
    root.setLevel(logging.DEBUG)
    for h in list(root.handlers):
        root.removeHandler(h)
    sh = logging.StreamHandler(sys.stderr)
    sh.setLevel(level)
    sh.setFormatter(logging.Formatter("%(message)s"))
    root.addHandler(sh)
    if logfile is not None:
        try:
            logfile.parent.mkdir(parents=True, exist_ok=True)
            fh = logging.FileHandler(logfile, encoding="utf-8")
            fh.setLevel(logging.DEBUG)
            fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
            root.addHandler(fh)
        except OSError:
            pass
    root.propagate = False


def _stage_module(stage: str):
    try:
        mod = importlib.import_module(f"omnitrack.stages.{stage}")
    except ModuleNotFoundError as exc:
        if exc.name == f"omnitrack.stages.{stage}":
            mod = None
        else:
            raise
    if mod is None or not hasattr(mod, "run"):
        issue = _ISSUE_OF_STAGE.get(stage)
        raise UsageError(f"'{stage.replace('_', '-')}' is not built yet in omnitrack {__version__}"
                         + (f" (issue #{issue})" if issue else ""))
    return mod


class _LazyStage:
    """The stage module, imported on first use — after the inputs and the config have been checked."""

    def __init__(self, stage: str):
        self._stage = stage
        self._mod = None

    def __getattr__(self, name):
        if self._mod is None:
            self._mod = _stage_module(self._stage)
        return getattr(self._mod, name)


def _run_stage(ctx: _Ctx, stage: str, fn):
    """Run ``fn(ws, cfg, mod)`` with logging to logs/<stage>.log, config resolution and error translation."""
    t0 = time.perf_counter()
    try:
        mod = _LazyStage(stage)
        ws = ctx.workspace()
        _setup_logging(ctx.verbosity, ws.log(stage))
        cfg = ctx.config(ws)
        result = fn(ws, cfg, mod)
        log.debug("%s finished in %.1f s", stage, time.perf_counter() - t0)
        return result
    except OmnitrackError as exc:
        _fail(stage, exc, exc.exit_code)
    except KeyboardInterrupt:
        click.echo(f"omnitrack {stage.replace('_', '-')}: interrupted; rerun to resume (finished sequences are kept)",
                   err=True)
        sys.exit(130)
    except click.exceptions.Exit:
        raise
    except Exception as exc:  # an omnitrack bug, not the user's fault: one line, traceback with -v
        if ctx.verbosity > 0:
            import traceback

            traceback.print_exc()
        _fail(stage, f"internal error: {type(exc).__name__}: {exc} (please report; rerun with -v for the traceback)",
              EXIT_DATA)


def _fail(stage: str, exc, code: int):
    from .errors import BatchError

    msg = str(exc).replace("\n", " ").strip() or type(exc).__name__
    name = stage.replace("_", "-")
    if isinstance(exc, BatchError) and exc.failures:
        for seq, why in exc.failures.items():
            click.echo(f"omnitrack {name}: {seq}: {why}", err=True)
    click.echo(f"omnitrack {name}: error: {msg}", err=True)
    sys.exit(code)


def _require_exists(path: str | Path, what: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{what} {p} does not exist")
    return p


def _expand_split(inputs, split):
    """With ``--split``, dataset folders become the list of that split's sequence sources."""
    if split is None:
        return list(inputs)
    from .io.frames import discover_sources

    return discover_sources(inputs, split=split)


def _with_cfg(cfg, section: str, **overrides):
    """Apply CLI overrides (non-None values) to a config section; the resolved config records them."""
    changes = {k: v for k, v in overrides.items() if v is not None}
    return cfg.replace(section, **changes) if changes else cfg


def _write_resolved(ws, cfg):
    from .config import write_resolved

    write_resolved(cfg, ws.config_resolved)


def _parse_pattern(text: str | None):
    if text is None:
        return None
    try:
        a, b = text.lower().split("x")
        cols, rows = int(a), int(b)
        if cols < 2 or rows < 2:
            raise ValueError
    except ValueError:
        raise UsageError(f"--pattern {text!r} is not COLSxROWS of inner corners, e.g. 9x6") from None
    return (cols, rows)


# ----------------------------------------------------------------------------------------------------------------
CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"], "max_content_width": 110}


@click.group(context_settings=CONTEXT_SETTINGS,
             epilog="""\b
Example (the whole pipeline on synthetic data):
  omnitrack -w work synth data/demo --preset demo
  omnitrack -w work extract-features data/demo          # uses the train split
  omnitrack -w work train-svm
  omnitrack -w work detect data/demo --split test
  omnitrack -w work track data/demo --split test
  omnitrack -w work evaluate data/demo

Exit codes: 0 ok (or up to date) · 1 bad input data / some sequences failed · 2 usage or config error ·
3 an evaluate --fail-under gate was not met.""")
@click.option("-w", "--workspace", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Workspace folder of artefacts [default: $OMNITRACK_WORKSPACE or ./omnitrack-work].")
@click.option("--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Config YAML with overrides [default: <workspace>/config.yaml if present].")
@click.option("-v", "--verbose", count=True, help="More log output (-v: debug, tracebacks of internal errors).")
@click.option("-q", "--quiet", is_flag=True, help="Only warnings and errors; no progress bars.")
@click.version_option(__version__, prog_name="omnitrack")
@click.pass_context
def cli(ctx, workspace, config_path, verbose, quiet):
    """omnitrack — detect and track people in omnidirectional (catadioptric / overhead fisheye) video,
    visible and thermal, straight off the raw donut image.

    Stages talk through artefacts in a workspace folder; rerunning a stage skips up-to-date sequences.
    """
    from .workspace import default_workspace_root

    ctx.obj = _Ctx(workspace or default_workspace_root(), config_path, -1 if quiet else verbose)
    _setup_logging(ctx.obj.verbosity)


# ---------------------------------------------------------------------------------------------------------- synth
@cli.command(context_settings=CONTEXT_SETTINGS, epilog="""\b
Examples:
  omnitrack synth data/demo --preset demo            # train/test splits, visible + thermal, 640x640
  omnitrack synth data/myrig --camera my_rig.yaml --preset mixed --jobs 2
  omnitrack synth data/boards --preset boards --boards 20
  omnitrack synth data/demo --preset demo --preview  # also writes data/demo/preview.png""")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--preset", type=click.Choice(["demo", "visible", "thermal", "mixed", "boards"]), default=None,
              help="What to render [default: synth.preset].")
@click.option("--seed", type=int, default=None, help="Seed; the same seed gives identical files.")
@click.option("--boards", type=int, default=None, help="Also render N checkerboard calibration views.")
@click.option("--split/--no-split", default=None, help="Write train/ and test/ with different seeds and layouts.")
@click.option("--camera", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Render through this camera.yaml (your own rig) instead of the presets.")
@click.option("--preview", is_flag=True, help="Write a contact sheet PNG with ground-truth boxes.")
@click.option("--jobs", type=int, default=1, show_default=True, help="Sequences rendered in parallel.")
@click.pass_obj
def synth(obj: _Ctx, out, preset, seed, boards, split, camera, preview, jobs):
    """Render a whole annotated synthetic dataset (videos, annotations, boards, true camera)."""

    def go(ws, cfg, mod):
        if camera is not None:
            _require_exists(camera, "camera file")
        cfg = _with_cfg(cfg, "synth", preset=preset, seed=seed)
        _write_resolved(ws, cfg)
        path = mod.run(ws, cfg.synth, out, preset=preset, seed=seed, boards=boards,
                       split=True if split is None else split, jobs=jobs, camera=camera, preview=preview,
                       progress=obj.progress)
        click.echo(f"dataset written to {path}")

    _run_stage(obj, "synth", go)


# ------------------------------------------------------------------------------------------------------ calibrate
@cli.command(context_settings=CONTEXT_SETTINGS, epilog="""\b
Examples:
  omnitrack calibrate boards/ --pattern 9x6 --square 25 --model auto
  omnitrack calibrate --corners calibration/corners.json --model mei
  omnitrack calibrate --model annulus thermal_clip.mp4      # mirror rim + blind disc only, no board
  omnitrack calibrate --model annulus frames/ --annotations gt.json   # + the rig's person size from annotations""")
@click.argument("images", required=False, type=click.Path(path_type=Path))
@click.option("--pattern", default=None, help="Inner corners COLSxROWS, e.g. 9x6.")
@click.option("--square", type=float, default=None, help="Square size (unit of the extrinsics, e.g. mm).")
@click.option("--model", type=click.Choice(["auto", "mei", "scaramuzza", "annulus"]), default=None,
              help="Camera model [default: calibrate.model].")
@click.option("--corners", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Calibrate from an omnitrack-corners JSON instead of images.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to write camera.yaml [default: <workspace>/camera.yaml].")
@click.option("--annotations", type=click.Path(path_type=Path), default=None,
              help="--model annulus: ground truth of some frames (omnitrack annotations, CEPDOF JSON, MOT gt.txt) "
                   "to fit the rig's person size [default: a generic equidistant-lens prior].")
@click.option("--fov", type=float, default=None,
              help="--model annulus without --annotations: field of view across the rim, degrees "
                   "[default: calibrate.annulus_fov_deg].")
@click.pass_obj
def calibrate(obj: _Ctx, images, pattern, square, model, corners, output, annotations, fov):
    """Calibrate a rig from checkerboard images (Mei / Scaramuzza), or find its mirror rim (annulus)."""

    def go(ws, cfg, mod):
        if images is None and corners is None:
            raise UsageError("give IMAGES (a folder of board images, or frames/video for --model annulus) "
                             "or --corners FILE")
        if images is not None:
            _require_exists(images, "input")
        if corners is not None:
            _require_exists(corners, "corners file")
        if annotations is not None:
            _require_exists(annotations, "annotations")
        pat = _parse_pattern(pattern)
        cfg = _with_cfg(cfg, "calibrate", model=model, pattern=pat, square=square, annulus_fov_deg=fov)
        if (annotations is not None or fov is not None) and cfg.calibrate.model != "annulus":
            raise UsageError("--annotations and --fov belong to --model annulus (a board calibration has a ray "
                             "model, so the person size comes from it)")
        _write_resolved(ws, cfg)
        path = mod.run(ws, cfg.calibrate, images=images, corners=corners, output=output, progress=obj.progress,
                       annotations=annotations)
        click.echo(f"camera written to {path}")

    _run_stage(obj, "calibrate", go)


# ----------------------------------------------------------------------------------------------- extract-features
@cli.command("extract-features", context_settings=CONTEXT_SETTINGS, epilog="""\b
Examples:
  omnitrack -w work extract-features data/demo                      # the train split of a synth dataset
  omnitrack -w work extract-features data/demo --descriptor ram-haar
  omnitrack -w work extract-features data/demo --descriptor unwrap-hog   # the baseline's training set""")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--descriptor", type=click.Choice(["ram-hog", "ram-haar", "ram-gradcode", "unwrap-hog"]),
              default=None, help="Descriptor [default: extract_features.descriptor].")
@click.option("--name", default=None, help="Name of the features artefact [default: the descriptor].")
@click.option("--force", is_flag=True, help="Recompute even if up to date.")
@click.option("--jobs", type=int, default=1, show_default=True, help="Sequences processed in parallel.")
@click.pass_obj
def extract_features(obj: _Ctx, dataset, descriptor, name, force, jobs):
    """Sample positive and negative windows from an annotated dataset and compute their descriptors."""

    def go(ws, cfg, mod):
        _require_exists(dataset, "dataset")
        cfg = _with_cfg(cfg, "extract_features", descriptor=descriptor, name=name)
        _write_resolved(ws, cfg)
        path = mod.run(ws, cfg, dataset, force=force, jobs=jobs, progress=obj.progress)
        click.echo(f"features written to {path}")

    _run_stage(obj, "extract_features", go)


# ------------------------------------------------------------------------------------------------------ train-svm
@cli.command("train-svm", context_settings=CONTEXT_SETTINGS, epilog="""\b
Examples:
  omnitrack -w work train-svm                        # features/ram-hog.npz -> models/ram-hog/
  omnitrack -w work train-svm --features ram-haar --name haar-v2""")
@click.option("--features", "features_name", default=None, help="features/<name>.npz to train on [default: the "
              "extract_features descriptor].")
@click.option("--name", default=None, help="Model name: models/<name>/ [default: the features name].")
@click.option("--force", is_flag=True, help="Retrain even if up to date.")
@click.option("--jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="Worker processes for the cross-validation fits and the hard-negative mining (same result).")
@click.pass_obj
def train_svm(obj: _Ctx, features_name, name, force, jobs):
    """Train the linear SVM (C by cross-validation, hard-negative mining, Platt posterior)."""

    def go(ws, cfg, mod):
        cfg = _with_cfg(cfg, "train_svm", name=name)
        _write_resolved(ws, cfg)
        path = mod.run(ws, cfg, features=features_name, force=force, progress=obj.progress, jobs=jobs)
        click.echo(f"model written to {path}")

    _run_stage(obj, "train_svm", go)


# --------------------------------------------------------------------------------------------------------- detect
@cli.command(context_settings=CONTEXT_SETTINGS, epilog="""\b
Examples:
  omnitrack -w work detect data/demo --split test    # a dataset's test sequences, shipped default model
  omnitrack -w work detect videos/*.mp4 --model ram-hog --jobs 2
  omnitrack -w work detect clip.mp4 --method unwrap-hog --overlay""")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--method", type=click.Choice(["ram-hog", "ram-haar", "ram-gradcode", "unwrap-hog"]), default=None,
              help="Detector [default: detect.method].")
@click.option("--model", default=None, help="models/<name> or a model folder [default: the shipped model].")
@click.option("--camera", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="camera.yaml [default: <workspace>/camera.yaml, or the dataset's own cameras].")
@click.option("--split", type=click.Choice(["train", "test"]), default=None,
              help="Of a dataset folder, only the sequences of this split.")
@click.option("--overlay", is_flag=True, help="Also write overlays/<seq>.mp4.")
@click.option("--force", is_flag=True, help="Recompute even if up to date.")
@click.option("--jobs", type=int, default=1, show_default=True, help="Videos processed in parallel.")
@click.pass_obj
def detect(obj: _Ctx, inputs, method, model, camera, split, overlay, force, jobs):
    """Detect people in videos or frame folders (polar scan, polar NMS)."""

    def go(ws, cfg, mod):
        for p in inputs:
            _require_exists(p, "input")
        if camera is not None:
            _require_exists(camera, "camera file")
        cfg = _with_cfg(cfg, "detect", method=method, model=model)
        _write_resolved(ws, cfg)
        sources = _expand_split(inputs, split)
        res = mod.run(ws, cfg, sources, camera=camera, overlay=overlay, force=force, jobs=jobs,
                      progress=obj.progress)
        if res is not None:
            click.echo(str(res))

    _run_stage(obj, "detect", go)


# ---------------------------------------------------------------------------------------------------------- track
@cli.command(context_settings=CONTEXT_SETTINGS, epilog="""\b
Examples:
  omnitrack -w work track                             # every detections/<seq>.csv, polar particle filter
  omnitrack -w work track data/demo --split test --tracker kalman-xy
  omnitrack -w work track --detections-only --detections det.txt""")
@click.argument("inputs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--tracker", type=click.Choice(["polar-pf", "kalman-xy"]), default=None,
              help="Tracker [default: track.tracker].")
@click.option("--detections-only", is_flag=True, help="Track from detections alone (no frames re-read).")
@click.option("--detections", type=click.Path(path_type=Path), default=None,
              help="External detections (MOT det.txt or CEPDOF rotated-box JSON) instead of detections/.")
@click.option("--split", type=click.Choice(["train", "test"]), default=None,
              help="Of a dataset folder, only the sequences of this split.")
@click.option("--overlay", is_flag=True, help="Also write overlay videos with ids and trails.")
@click.option("--force", is_flag=True, help="Recompute even if up to date.")
@click.option("--jobs", type=int, default=1, show_default=True, help="Sequences processed in parallel.")
@click.pass_obj
def track(obj: _Ctx, inputs, tracker, detections_only, detections, split, overlay, force, jobs):
    """Track people over time with the rotational-kinematics particle filter."""

    def go(ws, cfg, mod):
        for p in inputs:
            _require_exists(p, "input")
        if detections is not None:
            _require_exists(detections, "detections file")
        cfg = _with_cfg(cfg, "track", tracker=tracker)
        _write_resolved(ws, cfg)
        res = mod.run(ws, cfg, inputs=_expand_split(inputs, split) if inputs else [],
                      detections_only=detections_only, tracker=tracker,
                      detections=detections, jobs=jobs, force=force, overlay=overlay, progress=obj.progress)
        if res is not None and not isinstance(res, dict):
            click.echo(str(res))

    _run_stage(obj, "track", go)


# ------------------------------------------------------------------------------------------------------- evaluate
def _parse_gate(items):
    out = []
    for it in items:
        if "=" not in it:
            raise UsageError(f"--fail-under {it!r} is not METRIC=VALUE, e.g. --fail-under AP50=0.9")
        k, v = it.split("=", 1)
        try:
            out.append((k.strip(), float(v)))
        except ValueError:
            raise UsageError(f"--fail-under {it!r}: {v!r} is not a number") from None
    return tuple(out)


@cli.command(context_settings=CONTEXT_SETTINGS, epilog="""\b
Examples:
  omnitrack -w work evaluate data/demo                # detections/ and tracks/ against the dataset's annotations
  omnitrack -w work evaluate gt/ --predictions my_tracks/ --match rotated
  omnitrack -w work evaluate data/demo --fail-under AP50=0.9 --fail-under IDF1=0.8   # exit 3 if not met""")
@click.argument("gt", type=click.Path(path_type=Path))
@click.option("--predictions", type=click.Path(path_type=Path), default=None,
              help="Predictions folder/file [default: <workspace>/detections and <workspace>/tracks].")
@click.option("--match", type=click.Choice(["auto", "polar", "rotated", "aabb", "centre"]), default=None,
              help="How boxes are matched [default: evaluate.match].")
@click.option("--fail-under", "fail_under", multiple=True, metavar="METRIC=VALUE",
              help="Exit 3 when an overall metric is below VALUE (repeatable).")
@click.option("-o", "--output", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output folder [default: <workspace>/eval].")
@click.pass_obj
def evaluate(obj: _Ctx, gt, predictions, match, fail_under, output):
    """Score detections and tracks: AP, MR-FPPI, counts, CLEAR MOT, IDF1, HOTA."""

    def go(ws, cfg, mod):
        _require_exists(gt, "ground truth")
        if predictions is not None:
            _require_exists(predictions, "predictions")
        gates = _parse_gate(fail_under)
        cfg = _with_cfg(cfg, "evaluate", match=match)
        _write_resolved(ws, cfg)
        metrics = mod.run(ws, cfg.evaluate, gt, predictions=predictions, fail_under=gates, out=output)
        if hasattr(mod, "format_table") and metrics is not None:
            click.echo(mod.format_table(metrics))

    _run_stage(obj, "evaluate", go)


# ------------------------------------------------------------------------------------------------------ entry
def main(argv=None) -> int:
    """Console entry point. Click's own usage errors also become one line + exit 2."""
    try:
        cli.main(args=argv, prog_name="omnitrack", standalone_mode=False)
    except click.UsageError as exc:
        no_args = getattr(click.exceptions, "NoArgsIsHelpError", None)
        if no_args is not None and isinstance(exc, no_args) and exc.ctx is not None:
            click.echo(exc.ctx.get_help())
            return 0
        cmd = exc.ctx.command_path if exc.ctx is not None else "omnitrack"
        click.echo(f"{cmd}: error: {exc.format_message()} (see '{cmd} --help')", err=True)
        return EXIT_USAGE
    except click.exceptions.Abort:
        click.echo("omnitrack: aborted", err=True)
        return 130
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_DATA
    except click.ClickException as exc:
        click.echo(f"omnitrack: error: {exc.format_message()}", err=True)
        return exc.exit_code
    return 0


def _entry():  # pragma: no cover
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
