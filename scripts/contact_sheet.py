"""Contact sheet of a synthetic (or any omnitrack-dataset) folder: a grid of frames with their ground-truth polar
boxes (red: visibility > 0.5, orange: mostly occluded). Same as ``omnitrack synth --preview`` on an existing dataset.

    python scripts/contact_sheet.py OUT [--frames 8] [--thumb 360] [--out OUT/preview.png]
"""

from __future__ import annotations

import argparse


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--thumb", type=int, default=360)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    from omnitrack.synth.dataset import contact_sheet

    print(contact_sheet(a.dataset, n=a.frames, thumb=a.thumb, path=a.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
