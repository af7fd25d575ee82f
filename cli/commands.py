"""The subcommands of `tangleidx`: option parsing, one library call each, output formatting.

In: parsed options. Out: text on stdout (results) and stderr (progress, warnings, notes);
the exit status through ``ctx.exit`` / ``CLIError``. The library is imported inside each command
so that ``tangleidx --help`` stays fast; what the commands share is in :mod:`.common`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from . import output
from .common import (CLIError, epilog, index_argument, note_line, progress_bar,
                     skeleton_map_option, warn_line)
from .exit_codes import EXIT_BAD, EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_NOTHING, EXIT_OK
from .archive_options import index_option, open_archive, scheduler_option, use_scheduler

# ----------------------------------------------------------------------------------------- build

@click.command(epilog=epilog(
    "  tangleidx build sample_bvh -o samples.h5",
    "  tangleidx build captures/ -o all.h5 --jobs 4 --stride 2",
    "  tangleidx build /data/cmu -o cmu.h5 --pair 18_02.bvh 19_02.bvh",
    "  tangleidx build captures/ -o all.h5 --prune      # also drop clips whose files are gone",
    "  tangleidx build /shared/captures -o all.h5 --scheduler tcp://head:8786",
    "  tangleidx build captures/ -o all.h5 --scheduler local:4   # 4 Dask worker processes",
    "",
    "Pairing (first claim wins, each file in at most one pair):",
    "  1. pairs.csv in any folder: header name,file_a,file_b; paths relative to it",
    "  2. --pair A.bvh B.bvh (relative: capture folder first, then the current",
    "     directory); the clip is named after the common stem (hug_A/hug_B -> hug)",
    "  3. <name>_A.bvh + <name>_B.bvh (also _a/_b, _1/_2), in subfolders too:",
    "     sub/<name>; any other .bvh file is named in a warning and skipped",
    exits={EXIT_OK: "success: the index is written, or already up to date (a bad file is a "
                    "warning and skipped)",
           EXIT_BAD: "bad usage or bad input: no pair found, bad pairs.csv or skeleton map, a file "
                     "refused with --strict, an existing INDEX that is not an index",
           EXIT_INTERRUPTED: "interrupted (Ctrl-C; 143 for SIGTERM): INDEX is as it was; running "
                             "the build again finishes the work",
           EXIT_BROKEN_PIPE: None},
))
@click.argument("capture_dir", type=click.Path(path_type=Path))
@click.option("-o", "--output", "index_path", required=True, metavar="INDEX",
              type=click.Path(dir_okay=False, path_type=Path),
              help="The HDF5 index to write or update. Unchanged clips (same file contents) are kept "
                   "as they are; changed ones are indexed again.")
@click.option("-j", "--jobs", type=click.IntRange(min=0), default=0,
              help="Worker processes [default: 0 = one per CPU]; 1 = none, all in this process. "
                   "The index does not depend on it.")
@click.option("--stride", type=click.IntRange(min=1), default=None, metavar="K",
              help="Index every K-th frame of each clip (frames 0, K, 2K, ...) [default: the "
                   "existing index's stride, or 1 for a new index].")
@skeleton_map_option(help="TOML or JSON file mapping canonical joint names to the files' joint names, "
                         "for skeletons whose naming is not recognised automatically.", must_exist=False)
@click.option("--pair", "pairs", nargs=2, multiple=True, metavar="A.bvh B.bvh",
              type=click.Path(dir_okay=False, path_type=Path),
              help="Index these two files as one clip (A is character A). Repeatable.")
@click.option("--strict", is_flag=True,
              help="Fail (exit 2) on the first file that would be skipped: unreadable, malformed, "
                   "without a partner, or a refused pair.")
@click.option("--prune", is_flag=True,
              help="Drop clips from the index whose source files no longer exist.")
@click.option("--threshold", type=click.FloatRange(min=0, min_open=True), default=None, metavar="T",
              help="|GLI| threshold of a subtangle [default: the existing index's threshold, or 0.5 "
                   "for a new index]. Changing --stride, --threshold or --skeleton-map re-indexes "
                   "every clip.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Load and describe the clips on a Dask cluster (needs tangleidx[dask]): "
                   "tcp://HOST:PORT of a running 'dask scheduler', or local:N for N worker processes "
                   "here; --jobs is then unused. The workers read the files at the same paths "
                   "(see --upload); the index is the same. See docs/CLUSTER.md.")
@click.option("--upload", is_flag=True,
              help="With --scheduler: send each clip's files to the worker that loads it, for workers "
                   "that do not see the capture folder.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
def build(capture_dir, index_path, jobs, stride, skeleton_map, pairs, strict, prune, threshold, scheduler,
          upload, quiet):
    """Index the BVH pairs of CAPTURE_DIR into the HDF5 file INDEX.

    Each clip is two BVH files, one per character, with the same frame time. Every frame (or
    every K-th with --stride) is described by its TangleList and stored. Bad files are reported
    one line each on stderr and skipped (unless --strict). An interrupted build (Ctrl-C or a
    kill) leaves INDEX as it was; running it again finishes the work.
    """
    from tangleidx.build import build_index, build_params
    from tangleidx.errors import PairingError
    from tangleidx.parallel import usable_cpus
    from tangleidx.pairing import find_pairs

    def pairing_warn(message: str) -> None:
        if strict:
            raise PairingError(f"{message}; --strict refuses to skip it")
        warn_line(f"{message}; skipped")

    if index_path.parent.exists() and not index_path.parent.is_dir():
        raise CLIError(f"{index_path}: cannot write the index: {index_path.parent} is not a folder")
    sources = find_pairs(capture_dir, explicit_pairs=pairs, warn=pairing_warn)
    index_path.parent.mkdir(parents=True, exist_ok=True)   # like `mkdir -p`, once there is work to do
    notice = None if quiet else note_line
    stride, threshold = build_params(index_path, stride, threshold, notice=notice)
    if upload and scheduler is None:
        raise click.UsageError("--upload goes with --scheduler")
    run_build = build_index
    if scheduler is not None:
        from functools import partial

        from tangleidx.cluster import build_on_cluster
        run_build = partial(build_on_cluster, scheduler=scheduler, upload=upload)
    with progress_bar("indexing", unit="frame", unit_scale=True, quiet=quiet) as progress:
        report = run_build(
            sources, index_path, jobs=jobs or usable_cpus(), stride=stride, skeleton_map=skeleton_map,
            strict=strict, prune=prune, threshold=threshold, progress=progress, warn=warn_line,
            notice=notice,
        )
    if not quiet:
        click.echo(output.build_summary(report))


# ----------------------------------------------------------------------------------------- query

def _stdin_refs():
    """(line number, REF) for each non-blank, non-comment line of stdin."""
    for line_no, line in enumerate(sys.stdin, start=1):   # CliRunner swaps sys.stdin too
        text = line.strip()
        if text and not text.startswith("#"):
            yield line_no, text


@click.command(epilog=epilog(
    "  tangleidx query samples.h5 headlock:40",
    "  tangleidx query samples.h5 headlock@1.5 -k 3 --swap --exclude-clip",
    "  tangleidx query samples.h5 mine_A.bvh,mine_B.bvh:12 --format json",
    "  tangleidx query samples.h5 headlock:40 -k 5 --render pictures/",
    "  printf 'hug:10\\npiggyback:30\\n' | tangleidx query samples.h5 - --format tsv",
    "  tangleidx query samples.h5 - --format json < refs.txt | jq -r '.clip'",
    "  tangleidx query samples.h5 headlock:36-89 -k 5 --exclude-clip",
    "  tangleidx query samples.h5 headlock:36-89 -k 3 --export cuts/ --render pictures/",
    "",
    "REF forms (split at the LAST ':' or '@', so clip names may contain both):",
    "  CLIP:FRAME        frame number as in the clip's file (0 = first frame);",
    "                    it must be an indexed frame (see --stride of build)",
    "  CLIP@SECONDS      the indexed frame nearest to that time",
    "  A.bvh,B.bvh:FRAME a pair of files that need not be in the index",
    "                    (A.bvh,B.bvh@SECONDS works too)",
    "  -                 read one REF per line from stdin ('#' lines and blank lines",
    "                    are skipped); a bad line is reported and the rest answered",
    "",
    "SPAN forms (answered with the k best segments, by subsequence DTW):",
    "  CLIP:START-END    frames START..END (inclusive) of an indexed clip",
    "  CLIP@T0-T1        the indexed frames from T0 to T1 seconds",
    "  A.bvh,B.bvh:START-END  frames of a pair of files outside the index",
    "  Segment columns: rank, clip, start, end, start/end time, score (1 - the DTW cost",
    "  per unit of path length, docs/ALGORITHM.md 'Segment queries'), length (aligned",
    "  frame pairs); JSON and TSV add the frame fields of the segment's first frame.",
    "  --render DIR: a strip of each result's start, middle and end frames;",
    "  --export DIR: each result cut out of its clip's BVH files (see 'export').",
    "",
    "Output columns: query, rank, clip, frame, time (seconds), similarity",
    "(1 - D/(M1+M2): 1 = same tangles), distance D (TangleList edit distance).",
    "",
    "Several indexes (the same top-k as one index holding all their clips):",
    "  tangleidx query --index day1.h5 --index day2.h5 hug:40",
    "  tangleidx query --index archive/ day1/hug:40   # every archive/*.h5",
    "  tangleidx query --index indexes.txt - < refs.txt  # one index path per line",
    "  tangleidx query --index archive/ hug:40 --scheduler tcp://head:8786",
    exits={EXIT_OK: None,
           EXIT_NOTHING: "ran but some REF had no result at or above --min-similarity (the "
                         "others are still printed)",
           EXIT_BAD: "bad usage or bad input: bad REF, unreadable BVH files, not an index, an "
                     "--export file that exists already (in a stdin batch: some line; the others "
                     "are still answered)",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@click.argument("operands", nargs=-1, metavar="[INDEX] REF")
@index_option
@scheduler_option
@click.option("-k", "k", type=click.IntRange(min=1), default=10, show_default=True,
              help="Number of results per REF.")
@click.option("--format", "fmt", type=click.Choice(["table", "json", "tsv"]), default="table",
              show_default=True,
              help="table: aligned columns for people; json: one object per line; tsv: header + rows.")
@click.option("--swap", is_flag=True, help="Also match the frame with characters A and B exchanged.")
@click.option("--mirror", is_flag=True, help="Also match the left/right mirror image of the frame.")
@click.option("--method", type=click.Choice(["topology", "joints"]), default="topology", show_default=True,
              help="topology: TangleList similarity (the index); joints: the joint-position baseline "
                   "(both characters' joints after the best turn about the vertical and horizontal "
                   "shift, mean distance in body heights; reads the clips' BVH files, see "
                   "docs/RETRIEVAL.md). For joints, similarity = max(0, 1 - distance) and "
                   "--similarity does not apply.")
@click.option("--min-similarity", type=click.FloatRange(0, 1), default=0.0, show_default=True, metavar="S",
              help="Leave out results with similarity below S.")
@click.option("--exclude-clip", is_flag=True, help="Leave out the frames of the query's own clip (for A.bvh,B.bvh: "
                   "the indexed clip with the same two files, by content).")
@click.option("--similarity", type=click.Choice(["graded", "paper"]), default="graded", show_default=True,
              help="graded: weighted elements and the pair's relative pose (docs/ALGORITHM.md §6-7); "
                   "paper: Ho & Komura's s = 1 - D / (M1 + M2).")
@skeleton_map_option()
@click.option("--render", "render_dir", type=click.Path(file_okay=False, path_type=Path), metavar="DIR",
              help="Also draw each REF and its results (needs matplotlib): a contact sheet "
                   "DIR/query-<ref>.png and one DIR/query-<ref>-<rank>.png per result ('<ref>' with "
                   "characters other than letters, digits and . _ @ - turned into _).")
@click.option("--animate", is_flag=True,
              help="With --render: also DIR/query-<ref>-<rank>.gif, each result's clip from 0.5 s "
                   "before the match to 0.5 s after.")
@click.option("--export", "export_dir", type=click.Path(path_type=Path), metavar="DIR",
              help="For a SPAN: also cut each result segment out of its clip's BVH files into DIR "
                   "(created if missing), as 'tangleidx export' does.")
@click.option("--force", is_flag=True, help="With --export: overwrite files that exist already.")
@click.pass_context
def query(ctx, operands, indexes, scheduler, k, fmt, swap, mirror, method, min_similarity, exclude_clip,
          similarity, skeleton_map, render_dir, animate, export_dir, force):
    """Find the indexed frames whose tangles are most like the frame REF.

    Results are exact: the same top-k as comparing the query with every indexed frame, best
    first (ties by index order). With several indexes (--index), the same as one index holding
    all their clips; a batch on stdin is then answered once every index has been searched.
    """
    from tangleidx.errors import TangleIdxError

    if animate and render_dir is None:
        raise click.UsageError("--animate needs --render DIR (the folder for the GIFs)")
    if force and export_dir is None:
        raise click.UsageError("--force goes with --export DIR")
    archive, (ref,) = open_archive(operands, indexes, rest=1)
    use_scheduler(ctx, archive, scheduler)
    if render_dir is not None:
        if len(archive) > 1:
            raise CLIError("--render draws the results of one index; give a single INDEX")
        from tangleidx.render import picture_folder, require_matplotlib
        require_matplotlib()
        picture_folder(render_dir)
    batch = ref == "-"
    refs = _stdin_refs() if batch else [(None, ref)]
    status = EXIT_OK
    seen = 0
    tables = 0
    untangled: list[str] = []      # REFs whose frame has no tangles: one note at the end
    if method == "joints":
        if len(archive) > 1:
            raise CLIError("--method joints searches one index; give a single INDEX")
        answers = _joint_answers(archive.index(0), refs, skeleton_map, k, swap, mirror, min_similarity,
                                 exclude_clip)
    else:
        answers = _answers(archive, refs, skeleton_map, dict(
            k=k, swap=swap, mirror=mirror, min_similarity=min_similarity, exclude_own_clip=exclude_clip,
            similarity=similarity))
    for line_no, q, hits in answers:
        seen += 1
        if isinstance(q, _Span):       # CLIP:START-END etc.: segments (tangleidx.segments), one index
            try:
                if len(archive) > 1:
                    raise CLIError(f"{q.text}: segment queries search one index; give a single INDEX")
                status = max(status, _query_span(archive.index(0), q.text, k, fmt, swap, mirror, min_similarity,
                                                 exclude_clip, skeleton_map, tables, render_dir, similarity,
                                                 export_dir, force))
            except (TangleIdxError, CLIError) as exc:
                status = _batch_error(batch, line_no, exc)
                continue
            tables += 1
            continue
        if isinstance(q, TangleIdxError):
            status = _batch_error(batch, line_no, q)
            continue
        if export_dir is not None:
            note_line(f"{q.label}: --export cuts the segments of a SPAN query; not exporting a frame REF")
        if q.table.n_elements == 0 and similarity == "paper" and method != "joints":   # graded: ordered by pose
            untangled.append(q.label)
        records = [output.hit_record(q.label, rank, h, getattr(h, "frame_time", None)
                                     or archive.index(0).clip(h.clip).frame_time)
                   for rank, h in enumerate(hits, start=1)]
        if len(archive) > 1:     # which file each hit's row is in
            records = [{**r, "index": h.index} for r, h in zip(records, hits)]
        if fmt == "json":
            for r in records:
                click.echo(output.json_line(r))
        elif fmt == "tsv":
            if not tables:       # the header once, before the first answered REF's rows
                click.echo(output.tsv_header())
                tables = 1
            for r in records:
                click.echo(output.tsv_row(r))
        elif records:
            if tables:
                click.echo()
            click.echo(output.hits_table(q.label, records))
            tables += 1
        if not records:
            note_line(f"{q.label}: no result with similarity >= {min_similarity:g}")
            status = max(status, EXIT_NOTHING)
        if render_dir is not None:
            from tangleidx.render import render_query_results
            try:
                pictures = render_query_results(archive.index(0), q, hits, render_dir, skeleton_map=skeleton_map,
                                                animate=animate)
            except TangleIdxError as exc:
                status = _batch_error(batch, line_no, exc)
                continue
            gifs = sum(p.suffix == ".gif" for p in pictures)
            still = len(pictures) - 1 - gifs
            note_line(f"wrote {pictures[0]} and {still} result picture{'s' if still != 1 else ''}"
                      + (f" and {gifs} animation{'s' if gifs != 1 else ''}" if gifs else ""))
    if batch and seen == 0:
        raise CLIError("no REF on stdin (expected one REF per line)")
    if untangled:
        note_line(output.untangled_note(untangled))
    ctx.exit(status)


def _batch_error(batch: bool, line_no, exc: Exception) -> int:
    """A REF's error: raised for a single REF (the command's one-line error), else reported for
    its stdin line so the batch goes on; returns the batch's status for it."""
    if not batch:
        raise exc
    click.echo(f"tangleidx: error: stdin line {line_no}: {exc}", err=True)
    return EXIT_BAD


def _joint_answers(index, refs, skeleton_map, k, swap, mirror, min_similarity, exclude_clip):
    """As :func:`_answers`, by the joint-position baseline (one index)."""
    from tangleidx.errors import TangleIdxError
    from tangleidx.posedistance import joint_search, load_pose_table, query_pose
    from tangleidx.refs import is_span, resolve_ref

    poses = load_pose_table(index)
    for line_no, text in refs:
        if is_span(text):
            yield line_no, _Span(text), None
            continue
        try:
            q = resolve_ref(index, text, skeleton_map=skeleton_map)
            hits = [h for h in joint_search(index, poses, query_pose(index, poses, q, skeleton_map), k=k,
                                            swap=swap, mirror=mirror,
                                            exclude_clip=q.own_clip if exclude_clip else None)
                    if h.similarity >= min_similarity]
        except TangleIdxError as exc:
            yield line_no, exc, None
            continue
        yield line_no, q, hits


def _answers(archive, refs, skeleton_map, search_args):
    """(line number, Query, hits) for each (line number, REF) of ``refs``, or (line number,
    the TangleIdxError, None) for a bad REF. One index: each REF answered as it comes (a batch
    on a terminal answers line by line). Several: every REF read first, then each index loaded
    at most twice for all of them (:meth:`tangleidx.archive.Archive.query`)."""
    from tangleidx.errors import TangleIdxError
    from tangleidx.refs import is_span

    groups = ([r] for r in refs) if len(archive) == 1 else [list(refs)]
    for group in groups:
        frames = [(line_no, text) for line_no, text in group if not is_span(text)]
        answered = iter(archive.query([text for _, text in frames], skeleton_map=skeleton_map, **search_args))
        for line_no, text in group:
            if is_span(text):
                yield line_no, _Span(text), None
                continue
            r, hits = next(answered)
            yield (line_no, r, None) if isinstance(r, TangleIdxError) else (line_no, r.query, hits)


class _Span:
    """A SPAN REF (CLIP:START-END), answered by segments."""

    def __init__(self, text: str):
        self.text = text


def _query_span(index, text, k, fmt, swap, mirror, min_similarity, exclude_clip, skeleton_map, tables,
                render_dir, similarity, export_dir=None, force=False) -> int:
    """Answer one SPAN with segments (and draw or export them); the exit status it calls for."""
    from tangleidx.segments import resolve_span, search_segments

    sq = resolve_span(index, text, skeleton_map=skeleton_map)
    segs = search_segments(index, sq.table, k=k, swap=swap, mirror=mirror,
                           exclude_clip=sq.clip if exclude_clip else None, similarity=similarity)
    kept = [s for s in segs if s.score >= min_similarity]
    records = [output.segment_record(sq.label, rank, s) for rank, s in enumerate(kept, start=1)]
    if fmt == "json":
        for r in records:
            click.echo(output.json_line(r))
    elif fmt == "tsv":
        if not tables:
            click.echo(output.segment_tsv_header())
        for r in records:
            click.echo(output.segment_tsv_row(r))
    elif records:
        if tables:
            click.echo()
        click.echo(output.segments_table(sq.label, records))
    if not records:
        note_line(f"{sq.label}: no segment with score >= {min_similarity:g}")
        return EXIT_NOTHING
    if render_dir is not None:
        from tangleidx.animation import render_segments
        strips = render_segments(index, sq.label, kept, render_dir)
        note_line(f"wrote {len(strips)} strip{'s' if len(strips) != 1 else ''} (start, middle, end frames) "
                  f"into {render_dir}")
    if export_dir is not None:
        from tangleidx.export import export_segment

        from .export_commands import exported_line
        for s in kept:
            note_line(exported_line(export_segment(index, s, export_dir, force=force)))
    return EXIT_OK


# ------------------------------------------------------------------------------------------ show

@click.command(epilog=epilog(
    "  tangleidx show samples.h5 headlock:40",
    "  tangleidx show samples.h5 hug@2.0 --format json",
    "  tangleidx show samples.h5 mine_A.bvh,mine_B.bvh:0",
    "",
    "REF is CLIP:FRAME, CLIP@SECONDS or A.bvh,B.bvh:FRAME (see 'tangleidx query --help').",
    "Each TangleList element is (type, GLI, twist): type AB/BA/AA/BB says which ends",
    "were twisted, twist H/V alternates, N marks a non-rational remainder.",
    "With several indexes (--index, as for query) CLIP may be INDEXSTEM/CLIP.",
    exits={EXIT_OK: None, EXIT_BAD: "bad usage or bad input: bad REF, unreadable BVH files, not an index",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@click.argument("operands", nargs=-1, metavar="[INDEX] REF")
@index_option
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@skeleton_map_option()
def show(operands, indexes, fmt, skeleton_map):
    """Print the non-empty TangleLists of the frame REF, path pairs by name."""
    archive, (ref,) = open_archive(operands, indexes, rest=1)
    q = archive.resolve(ref, skeleton_map=skeleton_map).query
    if fmt == "json":
        click.echo(output.json_line(output.frame_record(q)))
    else:
        from tangleidx import format_frame
        click.echo(output.frame_title(q))
        click.echo(format_frame(q.table, 0))


# ------------------------------------------------------------------------------------------ info

@click.command(epilog=epilog(
    "  tangleidx info samples.h5",
    "  tangleidx info samples.h5 --format json | jq '.clips[].name'",
    "  tangleidx info day1.h5 day2.h5       # or --index archive/: each, then the total",
    exits={EXIT_OK: None, EXIT_BAD: "bad usage, or INDEX is missing or not a usable index",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@click.argument("operands", nargs=-1, metavar="INDEX...")
@index_option
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def info(operands, indexes, fmt):
    """Summarise INDEX: clips, frames, share of tangled frames, build parameters, format version.

    Several indexes: each in turn, then the total (JSON: one object, their summaries under
    "indexes").
    """
    archive, _ = open_archive(operands, indexes, rest=0)
    summaries = []
    for i in range(len(archive)):     # one index in memory at a time
        summaries.append(archive.index(i).summary())
    archive.release()
    if len(summaries) == 1:
        summary = summaries[0]
    else:
        summary = output.archive_summary(summaries)
    if fmt == "json":
        click.echo(output.json_line(summary))
    elif len(summaries) == 1:
        click.echo(output.index_summary_text(summary))
    else:
        click.echo("\n\n".join(output.index_summary_text(s) for s in summaries))
        click.echo()
        click.echo(output.archive_summary_text(summary))


# ---------------------------------------------------------------------------------------- verify

@click.command(epilog=epilog(
    "  tangleidx verify samples.h5 && echo ok",
    exits={EXIT_OK: "the index is sound ('INDEX: ok')",
           EXIT_BAD: "a fault was found (each on a line of stdout), or INDEX is missing or not an "
                     "index, or bad usage",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@index_argument
def verify(index_path):
    """Check the integrity of INDEX: layout, array shapes and ranges, offsets, per-frame masses.

    Prints 'ok' and exits 0 when nothing is wrong; otherwise prints one fault per line on
    stdout and exits 2.
    """
    from tangleidx.verify import verify as verify_index

    faults = verify_index(index_path)
    if faults:
        for fault in faults:
            click.echo(" ".join(str(fault).split()))
        raise CLIError(f"{index_path}: {len(faults)} fault{'s' if len(faults) != 1 else ''} found")
    click.echo(f"{index_path}: ok")


COMMANDS = (build, query, show, info, verify)
