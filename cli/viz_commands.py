"""The picture subcommands of `tangleidx`: render (one frame) and timeline (one clip).

In: parsed options. Out: a PNG, SVG or PDF file (by the output's extension) and one line on
stderr naming it; exit 2 with one line when matplotlib (the ``viz`` extra) is missing, the REF or
clip is bad, the output folder does not exist or the extension is not .png/.svg/.pdf. The
drawing is :mod:`tangleidx.render`; these commands only parse and call it.
"""

from __future__ import annotations

from pathlib import Path

import click

from .common import epilog, index_argument, note_line, open_index, progress_bar, skeleton_map_option
from .exit_codes import EXIT_BAD, EXIT_INTERRUPTED, EXIT_OK

# The picture commands print nothing on stdout (the note naming the file goes to stderr): no 141.
PICTURE_EXITS = {EXIT_OK: "the picture is written",
                 EXIT_BAD: "bad usage or bad input: bad REF or clip, no matplotlib (the viz extra), "
                           "FILE's folder missing or its extension not .png/.svg/.pdf, the clip's BVH "
                           "files moved or changed since the build",
                 EXIT_INTERRUPTED: None}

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


def _check_span_output(path: Path) -> None:
    """A SPAN's FILE: .gif (an animation) or .png/.svg/.pdf (a strip), in a folder that exists."""
    from tangleidx.animation import check_animation_output
    check_animation_output(path)


@click.command(epilog=epilog(
    "  tangleidx render samples.h5 headlock:40 -o headlock.png",
    "  tangleidx render samples.h5 hug@2.0 -o hug.svg --view front",
    "  tangleidx render samples.h5 mine_A.bvh,mine_B.bvh:12 -o mine.pdf --size 800x800",
    "  tangleidx render samples.h5 headlock:20-50 -o headlock.gif",
    "  tangleidx render samples.h5 hug@0.5-2.5 -o hug-strip.png",
    "",
    REF_TEXT,
    FORMAT_TEXT,
    "Colours: A blue, B green; vermilion: the fewest bones that carry 70 % of the",
    "|GLI| inside the frame's twist regions, thicker and more opaque the larger",
    "their share. The caption lists the frame's TangleLists: path pairs by name,",
    "heaviest first, with type, GLI, twist.",
    "",
    "SPAN (CLIP:START-END frames, CLIP@T0-T1 seconds) draws a span of a clip:",
    "to FILE.gif every frame at the clip's frame rate, to .png/.svg/.pdf a strip of",
    "up to 8 frames; each frame with its time and its TangleLists' summary, all",
    "seen by one camera (chosen on the span's most tangled frame).",
    "",
    "--view auto looks along the direction (front, side, or a grid of azimuths",
    "at elevations 10-45 degrees) in which A's and B's marked bones and their",
    "heads overlap least on screen; see docs/VIZ.md.",
    exits=PICTURE_EXITS,
))
@index_argument
@click.argument("ref", metavar="REF|SPAN")
@click.option("-o", "--output", "out", required=True, metavar="FILE",
              type=click.Path(dir_okay=False, path_type=Path),
              help="The picture to write (.png, .svg or .pdf; .gif for a SPAN).")
@click.option("--view", type=click.Choice(["front", "side", "top", "auto"]), default="auto", show_default=True,
              help="front: both characters side by side; side: along the line between their pelvises; "
                   "top: from above; auto: where the tangled segments overlap least.")
@click.option("--size", callback=_size, metavar="WxH", default=None,
              help="Picture size in pixels [default: 1000x1000; a GIF frame 560x640].")
@skeleton_map_option()
def render(index_path, ref, out, view, size, skeleton_map):
    """Draw the frame REF: both skeletons in 3-D, the bones that carry the tangle marked, the
    TangleLists as a caption; or a SPAN of frames as an animated GIF or a strip.

    The joint positions come from the clip's BVH files, reloaded from the paths in the index
    (they must not have moved or changed since the build).
    """
    from tangleidx.refs import is_span
    from tangleidx.render import DEFAULT_POSTURE_SIZE, MARK_SHARE, check_output, render_ref

    if is_span(ref):
        _check_span_output(out)    # before the index is opened: a bad FILE costs no work
        from tangleidx.animation import render_span
        with progress_bar("drawing", "frame", leave=False) as progress:
            anim = render_span(open_index(index_path), ref, out, view=view, size=size, progress=progress)
        what = (f"{len(anim.frames)} frames, {sum(anim.durations) / 1000:.2f} s" if anim.durations
                else f"a strip of {len(anim.frames)} frames")
        note_line(f"wrote {out} ({what}; view {anim.view.name}: elev {anim.view.elev:.0f}, "
                  f"azim {anim.view.azim:.0f})")
        return
    if out.suffix.lower() == ".gif":
        from tangleidx.errors import InputError
        raise InputError("a GIF shows a SPAN of frames: write CLIP:START-END or CLIP@T0-T1 "
                         "(e.g. hug:10-70), or pick .png, .svg or .pdf for one frame", out)
    check_output(out)          # before the index is opened: a bad FILE costs no work
    index = open_index(index_path)
    drawn = render_ref(index, ref, out, view=view, size=size or DEFAULT_POSTURE_SIZE,
                       skeleton_map=skeleton_map)
    n = sum(d.tangled for d in drawn)
    note_line(f"wrote {out} ({n} of {len(drawn)} bones marked: those that carry "
              f"{MARK_SHARE:.0%} of the tangle's |GLI|)")


@click.command(epilog=epilog(
    "  tangleidx timeline samples.h5 headlock -o headlock-timeline.png",
    "  tangleidx timeline samples.h5 hug -o hug.pdf --size 1600x1200",
    "",
    FORMAT_TEXT,
    "Rows: the path pairs (A's path x B's path) tangled in at least one frame;",
    "columns: the clip's indexed frames, by time. Colour: the path pair's |GLI|",
    "mass (sum over its TangleList); grey below the threshold, yellow to red",
    "above it, white where the path pair has no element.",
    exits=PICTURE_EXITS,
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


@click.command(epilog=epilog(
    "  tangleidx view samples.h5 headlock:40 -o headlock.html",
    "  tangleidx view samples.h5 hug@2.0 -k 5 --exclude-clip --swap -o hug.html",
    "",
    REF_TEXT,
    "The page is one file with no network use (data and viewer inline): the query and",
    "its results as 3-D skeletons, each result turned and shifted onto the query; drag",
    "to turn all panels, wheel to zoom, Play or the slider to move in time (the clip",
    "from --seconds before each match to --seconds after); the bones that carry the",
    "tangle in vermilion; the result table beside. URL parameters: #elev=20&azim=120",
    "&zoom=1.5&t=0.3 (see docs/VIZ.md).",
    exits={EXIT_OK: "the page is written",
           EXIT_BAD: "bad usage or bad input: bad REF, FILE's folder missing or its extension not "
                     ".html, the clips' BVH files moved or changed since the build",
           EXIT_INTERRUPTED: None},
))
@index_argument
@click.argument("ref", metavar="REF")
@click.option("-o", "--output", "out", required=True, metavar="FILE.html",
              type=click.Path(dir_okay=False, path_type=Path), help="The page to write.")
@click.option("-k", "k", type=click.IntRange(min=1, max=50), default=10, show_default=True,
              help="Number of results shown.")
@click.option("--swap", is_flag=True, help="Also match the frame with characters A and B exchanged.")
@click.option("--mirror", is_flag=True, help="Also match the left/right mirror image of the frame.")
@click.option("--min-similarity", type=click.FloatRange(0.0, 1.0), default=0.0, show_default=True, metavar="S",
              help="Leave out results with similarity below S (0..1).")
@click.option("--exclude-clip", is_flag=True, help="Leave out the frames of the query's own clip.")
@click.option("--seconds", type=click.FloatRange(0.0, 10.0), default=1.0, show_default=True,
              help="Clip shown before and after each match, seconds.")
@skeleton_map_option()
def view(index_path, ref, out, k, swap, mirror, min_similarity, exclude_clip, seconds, skeleton_map):
    """Write an HTML page to explore REF and its results in 3-D: rotate, zoom, play, scrub."""
    from tangleidx.errors import InputError
    from tangleidx.refs import resolve_ref
    from tangleidx.search import search
    from tangleidx.viewer import write_viewer

    if out.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"the viewer is an HTML page: name it .html, not {out.suffix or 'no extension'!r}", out)
    if not out.parent.is_dir():
        raise InputError(f"cannot write the page: folder {out.parent} does not exist", out)
    index = open_index(index_path)
    q = resolve_ref(index, ref, skeleton_map=skeleton_map)
    hits = search(index, q.table, k=k, swap=swap, mirror=mirror, min_similarity=min_similarity,
                  exclude_clip=q.clip if exclude_clip else None)
    write_viewer(index, q, hits, out, seconds=seconds, skeleton_map=skeleton_map)
    size = out.stat().st_size
    note_line(f"wrote {out} (the query and {len(hits)} result{'s' if len(hits) != 1 else ''}, "
              f"{size / 1e6:.1f} MB; open it in a browser)")


COMMANDS = [render, timeline, view]
