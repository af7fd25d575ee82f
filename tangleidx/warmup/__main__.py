"""``python -m tangleidx.warmup [--if-cold]``: compile the kernels ahead (the command line of
:mod:`tangleidx.warmup`, kept out of the importable module)."""

from __future__ import annotations

import sys

from . import kernel_cache_is_cold, warm_up

def main(argv: list[str] | None = None) -> int:
    """``python -m tangleidx.warmup [--if-cold]``: compile the kernels now (with ``--if-cold``
    only when :func:`kernel_cache_is_cold`); one line on stderr, as ``python -m tangleidx.samples``
    is this module's own command line."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m tangleidx.warmup",
                                     description="Compile tangleidx's numba kernels ahead of the first command.")
    parser.add_argument("--if-cold", action="store_true", help="do nothing when the kernels are cached already")
    args = parser.parse_args(argv)
    cold = kernel_cache_is_cold()
    if args.if_cold and not cold:
        return 0
    if cold:
        print("tangleidx: compiling the kernels, once, about 20 s ...", file=sys.stderr, flush=True)
    seconds = warm_up()
    state = "compiled" if cold else "were already compiled; loaded"
    print(f"tangleidx: kernels {state} ({seconds:.1f} s)", file=sys.stderr)
    return 0



if __name__ == "__main__":
    sys.exit(main())
