"""Command line of the sample generator: ``python -m tangleidx.samples OUT_DIR [SCENE ...]``.

In: the output folder and optional scene names. Out: the written BVH paths on stdout, exit 0;
an unknown scene is an argparse usage error (exit 2). The generator is :mod:`tangleidx.samples`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import SCENES, generate


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m tangleidx.samples OUT_DIR [SCENE ...]``."""
    parser = argparse.ArgumentParser(prog="python -m tangleidx.samples",
                                     description="Write the synthetic two-person sample BVH clips.")
    parser.add_argument("out_dir", help="directory to write <name>_A.bvh / <name>_B.bvh into")
    parser.add_argument("scenes", nargs="*", metavar="SCENE",
                        help=f"scenes to write (default: all of {', '.join(SCENES)})")
    args = parser.parse_args(argv)
    unknown = [s for s in args.scenes if s not in SCENES]
    if unknown:
        parser.error(f"unknown scene(s) {', '.join(unknown)}; known: {', '.join(SCENES)}")
    for path in generate(args.out_dir, args.scenes or None):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
