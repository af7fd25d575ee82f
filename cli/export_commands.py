"""The `tangleidx export` subcommand: a span of an indexed clip as two BVH files.

In: parsed options (INDEX, a SPAN, the output folder). Out: the two files written by
:func:`tangleidx.export.export_span` and one line on stderr naming them; exit 2 with one line
for a bad SPAN, moved or changed sources, or an existing output file without --force.
"""

from __future__ import annotations

from pathlib import Path

import click

from .common import epilog, index_argument, note_line, open_index
from .exit_codes import EXIT_BAD, EXIT_INTERRUPTED, EXIT_OK


def exported_line(done) -> str:
    """The note naming what an export wrote."""
    n = done.end - done.start + 1
    return (f"wrote {done.file_a} and {done.file_b} (clip {done.clip}, frames {done.start}-{done.end}, "
            f"{n} frame{'s' if n != 1 else ''})")


@click.command(epilog=epilog(
    "  tangleidx export samples.h5 headlock:36-89 -o cuts/",
    "  tangleidx export samples.h5 hug@0.5-2.5 -o cuts/ --force",
    "  tangleidx build cuts/ -o cuts.h5        # the cut files pair by name",
    "",
    "SPAN forms:",
    "  CLIP:START-END  frames START..END (inclusive) as numbered in the clip's",
    "                  files, also between the indexed frames of a --stride index",
    "  CLIP@T0-T1      from the indexed frame nearest T0 to the one nearest T1",
    "",
    "Writes DIR/<clip>_<start>-<end>_A.bvh and _B.bvh (in the clip name, characters",
    "other than letters, digits and . _ @ - become _, so day2/lift -> day2_lift):",
    "the source files' bytes with the hierarchy and 'Frame Time:' kept verbatim,",
    "'Frames:' rewritten and only the motion lines of the chosen frames. DIR is",
    "created if missing. The sources must be unchanged since the build (sha256).",
    exits={EXIT_OK: "both files are written",
           EXIT_BAD: "bad usage or bad input: bad SPAN, not an index, the clip's BVH files moved or "
                     "changed since the build, an output file exists already (without --force), DIR "
                     "is a file",
           EXIT_INTERRUPTED: None},
))
@index_argument
@click.argument("span", metavar="SPAN")
@click.option("-o", "--output", "out_dir", required=True, metavar="DIR",
              type=click.Path(path_type=Path),      # a file there: the library's one-line error
              help="The folder to write the two BVH files into (created if missing).")
@click.option("--force", is_flag=True, help="Overwrite output files that exist already.")
def export(index_path, span, out_dir, force):
    """Cut the frames of SPAN out of its clip's two BVH files, into DIR.

    The two files have the source's hierarchy and frame time, so they open in Blender or
    MotionBuilder as the source does, and 'tangleidx build DIR' pairs them as one clip.
    """
    from tangleidx.export import export_span

    note_line(exported_line(export_span(open_index(index_path), span, out_dir, force=force)))


COMMANDS = (export,)
