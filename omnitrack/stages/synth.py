"""``omnitrack synth OUT``: render a synthetic annotated dataset (videos, frames, annotations, true camera, boards)."""

from __future__ import annotations

from pathlib import Path

from ..config.synth import SynthConfig
from ..errors import InputDataError, UsageError
from ..workspace import Workspace


def _section(cfg) -> SynthConfig:
    if cfg is None:
        return SynthConfig()
    if isinstance(cfg, SynthConfig):
        return cfg
    return getattr(cfg, "synth")


def run(ws: Workspace, cfg, out, preset: str | None = None, seed: int | None = None, boards: int | None = None,
        split: bool = True, jobs: int = 1, camera: str | Path | None = None, preview: bool = False,
        progress: bool = True) -> Path:
    """Render the dataset into ``out`` (CLI flags override the ``synth`` config section where given).

    ``camera``: a user's camera.yaml — every sequence is rendered through that rig (it needs ``height_m``).
    ``split=False`` renders the train split only. Returns the dataset folder. The dataset lives in ``out``, not in
    the workspace ``ws`` (synth writes no workspace artefacts; ``ws`` is accepted for the uniform stage signature).
    """
    from ..synth.dataset import build_dataset, config_for

    if out is None:
        raise UsageError("synth needs an output folder: omnitrack synth OUT")
    sc = config_for(_section(cfg), preset=preset, seed=seed, boards=boards)
    user_cam = None
    if camera is not None:
        from .. import camera as cam_mod

        user_cam = cam_mod.load(camera)
        if user_cam.height_m is None:
            raise InputDataError(f"{camera}: camera has no height_m; synth needs the rig's height above the floor "
                                 f"(add 'height_m: 2.8' to the camera.yaml)")
    out = build_dataset(sc, out, user_camera=user_cam, jobs=jobs, preview=preview, progress=progress,
                        splits=("train", "test") if split else ("train",))
    return Path(out)
