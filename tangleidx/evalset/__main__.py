"""``python -m tangleidx.evalset OUT_DIR``: write the labelled evaluation set (the command line of
:mod:`tangleidx.evalset`, kept out of the importable module)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import TangleIdxError
from . import DEFAULT_CLIPS, DEFAULT_FRAMES, DEFAULT_SEED, generate

def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m tangleidx.evalset OUT_DIR [--clips N] [--frames F] [--seed S]``."""
    parser = argparse.ArgumentParser(prog="python -m tangleidx.evalset",
                                     description="Write the labelled evaluation set (BVH pairs + labels.csv).")
    parser.add_argument("out_dir")
    parser.add_argument("--clips", type=int, default=DEFAULT_CLIPS, help="clips per kind")
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help="frames per clip")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    args = parser.parse_args(argv)
    if args.clips < 1 or args.frames < 2:
        parser.error("--clips must be >= 1 and --frames >= 2")
    try:
        paths = generate(args.out_dir, args.clips, args.frames, args.seed)
    except TangleIdxError as exc:
        parser.error(str(exc))
    print(f"wrote {len(paths) - 1} BVH files and {paths[-1]}")
    return 0



if __name__ == "__main__":
    sys.exit(main())
