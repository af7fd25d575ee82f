"""The picture subcommands of `tangleidx`: render (one frame) and timeline (one clip).

In: parsed options. Out: a PNG, SVG or PDF file (by the output's extension) and one line on
stderr naming it; exit 2 with one line when matplotlib (the ``viz`` extra) is missing, the REF or
clip is bad, the output folder does not exist or the extension is not .png/.svg/.pdf. The
drawing is :mod:`tangleidx.render`; these commands only parse and call it.
"""

from __future__ import annotations

from pathlib import Path

import click

from .common import epilog, index_argument, note_line, open_index, skeleton_map_option

REF_TEXT = "REF is CLIP:FRAME, CLIP@SECONDS or A.bvh,B.bvh:FRAME (see 'tangleidx query --help')."
FORMAT_TEXT = "The picture is PNG, SVG or PDF by the extension of FILE (PNG when it has none)."


def _size(ctx, param, value):
    if value is None:
        return None
    from tangleidx.errors import InputError
    from tangleidx.render import parse_size
    try:
        return parse_size(value)
    except InputError as exc:
        raise click.BadParameter(str(exc)) from None


@click.command(epilog=epilog(
    "  tangleidx render samples.h5 headlock:40 -o headlock.png",
    "  tangleidx render samples.h5 hug@2.0 -o hug.svg --view front",
    "  tangleidx render samples.h5 mine_A.bvh,mine_B.bvh:12 -o mine.pdf --size 800x800",
    "",
    REF_TEXT,
    FORMAT_TEXT,
    "Colours: A blue, B green; segments in a tangle vermilion, thicker and more",
    "opaque the more twist regions (by |GLI|) they are in. The caption lists the",
    "frame's TangleLists: path pairs by name, heaviest first, with type, GLI, twist.",
    "",
    "--view auto looks along the direction (front, side, or a grid of azimuths",
    "at elevations 0-45 degrees) in which A's and B's tangled segments overlap",
    "least on screen; see docs/VIZ.md.",
))
@index_argument
@click.argument("ref", metavar="REF")
@click.option("-o", "--output", "out", required=True, metavar="FILE",
              type=click.Path(dir_okay=False, path_type=Path), help="The picture to write (.png, .svg or .pdf).")
@click.option("--view", type=click.Choice(["front", "side", "top", "auto"]), default="auto", show_default=True,
              help="front: both characters side by side; side: along the line between their pelvises; "
                   "top: from above; auto: where the tangled segments overlap least.")
@click.option("--size", callback=_size, metavar="WxH", default=None,
              help="Picture size in pixels [default: 1000x1000].")
@skeleton_map_option()
def render(index_path, ref, out, view, size, skeleton_map):
    """Draw the frame REF: both skeletons in 3-D, the tangled segments marked, the TangleLists
    as a caption.

    The joint positions come from the clip's BVH files, reloaded from the paths in the index
    (they must not have moved or changed since the build).
    """
    from tangleidx.render import DEFAULT_POSTURE_SIZE, check_output, render_ref

    check_output(out)          # before the index is opened: a bad FILE costs no work
    index = open_index(index_path)
    drawn = render_ref(index, ref, out, view=view, size=size or DEFAULT_POSTURE_SIZE,
                       skeleton_map=skeleton_map)
    n = sum(d.tangled for d in drawn)
    note_line(f"wrote {out} ({n} of {len(drawn)} segments in a tangle)")


@click.command(epilog=epilog(
    "  tangleidx timeline samples.h5 headlock -o headlock-timeline.png",
    "  tangleidx timeline samples.h5 hug -o hug.pdf --size 1600x1200",
    "",
    FORMAT_TEXT,
    "Rows: the path pairs (A's path x B's path) tangled in at least one frame;",
    "columns: the clip's indexed frames, by time. Colour: the path pair's |GLI|",
    "mass (sum over its TangleList); grey below the threshold, yellow to red",
    "above it, white where the path pair has no element.",
))
@index_argument
@click.argument("clip", metavar="CLIP")
@click.option("-o", "--output", "out", required=True, metavar="FILE",
              type=click.Path(dir_okay=False, path_type=Path), help="The picture to write (.png, .svg or .pdf).")
@click.option("--size", callback=_size, metavar="WxH", default=None,
              help="Picture size in pixels [default: 1200 wide, 22 pixels per row].")
def timeline(index_path, clip, out, size):
    """Draw which path pairs of CLIP are tangled when: a heat map of the path pairs' |GLI| mass
    over the clip's frames, with the threshold marked on the colour bar."""
    from tangleidx.render import check_output, render_timeline

    check_output(out)
    index = open_index(index_path)
    rows = render_timeline(index, clip, out, size=size)
    note_line(f"wrote {out} ({len(rows)} path pair{'s' if len(rows) != 1 else ''} tangled in some frame)")


COMMANDS = [render, timeline]
