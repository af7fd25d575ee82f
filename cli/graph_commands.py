"""The motion-graph subcommands of `tangleidx`: graph (build one) and synth (walk it).

In: parsed options. Out: `graph` writes the node-link JSON and the GraphML and prints the
graph's statistics on stdout (a table, or one JSON object with --format json); `synth` writes
``<name>_A.bvh``, ``<name>_B.bvh`` and ``<name>.walk.json`` and prints one summary line. Bad
input (index, graph file, options) is one line on stderr and exit 2. The work is
:mod:`tangleidx.graph` and :mod:`tangleidx.synth`; these commands only parse and call them.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import click

from . import output
from .common import LibraryDefault, epilog, index_argument, note_line, open_index, progress_bar
from .exit_codes import EXIT_BAD, EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_NOTHING, EXIT_OK


def _graph_default(name: str):
    """The library's default of GraphParams field ``name``, read when click needs it."""
    def default():
        from tangleidx import graph as G
        return getattr(G.GraphParams(), name)
    return default


def graph_defaults() -> dict:
    """The defaults of the `graph` command's thresholds, as click gives them."""
    ctx = click.Context(graph)
    return {p.name: p.get_default(ctx) for p in graph.params
            if p.name in ("min_similarity", "max_pose_distance", "min_clip_gap", "blend")}


def stats_text(stats: dict, params: dict, json_path: Path | None, graphml_path: Path | None) -> str:
    """The human summary of a graph's statistics (without a graph, ``json_path`` None: what
    was found before no cycle was left)."""
    c = stats.get("component")
    k = stats["candidates"]
    n = output.plural
    lines = [
        f"motion graph    {json_path} (GraphML {graphml_path})" if json_path else "motion graph    none written",
        f"library         {n(stats['clips'], 'clip')}, {n(stats['frames'], 'frame')} ({stats['indexed_frames']} "
        f"indexed), {n(len(stats['groups']), 'skeleton group')}",
        f"parameters      min similarity {params['min_similarity']:g}, max pose distance "
        f"{params['max_pose_distance']:g} body heights, min clip gap {n(params['min_clip_gap'], 'frame')}, "
        f"blend {params['window']:g} s",
        f"window pairs    {k['grid']} -> mass bound {k['bound']} -> local minima {k['minima']} -> "
        f"pose distance {k['pose']}",
        f"stable windows  {k['exact']} of {k['pose']} ({k['window_pairs']} frame pairs inside: "
        f"{k['window_pairs'] - k['exact_pairs']} ruled out by the mass bound, {k['exact_pairs']} compared exactly)",
        f"before          {n(stats['nodes'], 'node')}, {n(stats['edges'], 'edge')} "
        f"({n(stats['transitions'], 'transition')}, {n(stats['continuations'], 'continuation')})",
    ]
    if c is not None:
        lines += [
            f"kept component  {n(c['nodes'], 'node')}, {n(c['edges'], 'edge')} ({n(c['transitions'], 'transition')}, "
            f"{n(c['continuations'], 'continuation')}), {n(c['frames'], 'frame')} = {c['seconds']:.2f} s "
            f"({100 * c['share_of_frames']:.1f}% of the frames)",
            f"its clips       {', '.join(c['clips'])}",
        ]
    if stats["transitions_by_clip_pair"]:
        rows = [(t["from"], t["to"], t["found"], t["kept"]) for t in stats["transitions_by_clip_pair"]]
        lines += ["", "transitions by pair of clips:",
                  output.aligned(("from", "to", "found", "kept"), rows, right=(False, False, True, True))]
    return "\n".join(lines)


@click.command(epilog=epilog(
    "  tangleidx graph samples.h5 -o samples_graph.json",
    "  tangleidx graph samples.h5 -o g.json --min-similarity 0.9 --max-pose-distance 0.04",
    "  tangleidx graph samples.h5 -o g.json --format json | jq .component",
    "",
    "A transition (clip p, frame i) -> (clip q, frame j) plays p up to i-1, blends",
    "p's frames i.. into q's frames j.. over the --blend window, then plays q. It",
    "is kept when (1) the pose distance of the two windows is a local minimum over",
    "all (i, j) of the two clips and <= --max-pose-distance: mean joint distance of",
    "both characters, after turning and shifting q's pair onto p's (their pelvis",
    "and hips), in body heights; (2) the TangleList similarity of every pair of",
    "the window's frames (p's and q's) is >= --min-similarity (roles kept: no swap,",
    "no mirror); (3) within one clip, |i - j| >= --min-clip-gap. Only clips whose",
    "files share a skeleton hierarchy are joined. The largest strongly connected",
    "component is kept, so a walk never dead-ends. See docs/MOTION_GRAPH.md.",
    exits={EXIT_OK: "the graph is written (GRAPH and the GraphML)",
           EXIT_NOTHING: "ran but no transition makes a cycle: no graph is written; the statistics "
                         "are printed and the hint names what can still move",
           EXIT_BAD: "bad usage or bad input: not an index, the clips' BVH files moved or changed, "
                     "GRAPH's folder missing",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@index_argument
@click.option("-o", "--output", "graph_path", required=True, metavar="GRAPH",
              type=click.Path(dir_okay=False, path_type=Path),
              help="The node-link JSON to write (networkx.node_link_graph reads it).")
@click.option("--graphml", "graphml_path", metavar="FILE", type=click.Path(dir_okay=False, path_type=Path),
              help="Where the GraphML goes [default: GRAPH with the suffix .graphml].")
@click.option("--min-similarity", type=click.FloatRange(0, 1), default=_graph_default("min_similarity"),
              cls=LibraryDefault, show_default=True, metavar="S",
              help="Least TangleList similarity between any two frames of a transition's window.")
@click.option("--max-pose-distance", type=click.FloatRange(min=0), default=_graph_default("max_pose_distance"),
              cls=LibraryDefault, show_default=True, metavar="D", help="Largest pose distance of a transition, in body heights.")
@click.option("--min-clip-gap", type=click.IntRange(min=1), default=_graph_default("min_clip_gap"),
              cls=LibraryDefault, show_default=True, metavar="F", help="Frames a transition inside one clip must jump.")
@click.option("--blend", type=click.FloatRange(min=0, min_open=True), default=_graph_default("window"),
              cls=LibraryDefault, show_default=True, metavar="SECONDS",
              help="The blend window the transitions are checked over (synth may blend less, not more).")
@click.option("--similarity", type=click.Choice(["graded", "paper"]), default=_graph_default("similarity"),
              cls=LibraryDefault, show_default=True,
              help="The TangleList similarity of the transition test (see tangleidx query --similarity).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True,
              help="How to print the statistics.")
@click.pass_context
def graph(ctx, index_path, graph_path, graphml_path, min_similarity, max_pose_distance, min_clip_gap, blend, similarity,
          fmt):
    """Build the motion graph of INDEX and write it to GRAPH (JSON) and GraphML.

    The clips' BVH files are read again from where the index found them (they must be unchanged).
    """
    from tangleidx import graph as G

    graph_path, graphml_path = G.graph_paths(graph_path, graphml_path)    # before any work
    params = G.GraphParams(min_similarity=min_similarity, max_pose_distance=max_pose_distance,
                           min_clip_gap=min_clip_gap, window=blend, similarity=similarity)
    index = open_index(index_path)
    try:
        with progress_bar("clip pairs", unit="pair", leave=False) as progress:
            g = G.build_graph(index, params, progress=progress)
    except G.NoGraphError as exc:      # ran, found nothing: what it found, then why, exit 1
        if fmt == "json":
            click.echo(output.json_line({"graph": None, "graphml": None, "params": asdict(params), **exc.stats}))
        else:
            click.echo(stats_text(exc.stats, asdict(params), None, None))
        note_line(str(exc))
        ctx.exit(EXIT_NOTHING)
    G.write_graph(g, graph_path, graphml_path)
    if fmt == "json":
        click.echo(output.json_line({"graph": str(graph_path), "graphml": str(graphml_path),
                                     "params": G.node_link_data(g)["graph"]["params"], **g.stats}))
    else:
        click.echo(stats_text(g.stats, G.node_link_data(g)["graph"]["params"], graph_path, graphml_path))


@click.command(epilog=epilog(
    "  tangleidx synth samples.h5 samples_graph.json --seconds 20 --seed 7 -o out/",
    "  tangleidx synth samples.h5 g.json --seconds 10 -o out/ --blend 0.2 --name walk1",
    "  tangleidx build out/ -o out.h5         # index what was made",
    "",
    "The walk starts at a node drawn by numpy's default_rng(SEED) and takes an",
    "out-edge drawn uniformly at each node's end. At each transition both",
    "characters are blended over --blend seconds (joint rotations by quaternion",
    "slerp, positions linearly), the new segment turned about the vertical and",
    "shifted so the pair continues where the previous segment ended. Files: OUT_DIR/",
    "NAME_A.bvh and NAME_B.bvh (the source skeletons), NAME.walk.json (the walk and",
    "the output frames of every blend window). Same seed, same bytes.",
    exits={EXIT_OK: "the three files are written",
           EXIT_BAD: "bad usage or bad input: not an index or graph, a graph of another index, "
                     "the clips' BVH files moved or changed, --blend longer than the graph's",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@index_argument
@click.argument("graph_path", metavar="GRAPH", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--seconds", type=click.FloatRange(min=0, min_open=True), required=True, metavar="T",
              help="Length of the motion to make.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, metavar="N",
              help="Seed of the random walk.")
@click.option("-o", "--output", "out_dir", required=True, metavar="OUT_DIR",
              type=click.Path(file_okay=False, path_type=Path), help="Folder for the files (created if needed).")
@click.option("--blend", type=click.FloatRange(min=0, min_open=True), default=None, metavar="SECONDS",
              help="Blend time at a transition [default: the graph's --blend]; at most the graph's.")
@click.option("--name", default="synth", show_default=True, help="Stem of the output file names.")
def synth(index_path, graph_path, seconds, seed, out_dir, blend, name):
    """Make SECONDS of new two-character motion by a random walk over GRAPH (built from INDEX)."""
    from tangleidx.graph import read_graph
    from tangleidx.synth import synthesize, write_synthesis

    g = read_graph(graph_path)
    index = open_index(index_path)
    s = synthesize(index, g, seconds, seed=seed, blend=blend)
    pa, pb, pj = write_synthesis(s, out_dir, name, extra={"graph": str(graph_path), "index": str(index_path)})
    clips = sorted({r["clip"] for r in s.runs})
    n = output.plural
    click.echo(f"{pa}, {pb}: {n(s.n_frames, 'frame')} ({s.n_frames * s.frame_time:.2f} s), "
               f"{n(len(s.windows), 'transition')} over {n(len(s.walk), 'node')} of "
               f"{'clip' if len(clips) == 1 else 'clips'} {', '.join(clips)}; walk in {pj}")


COMMANDS = (graph, synth)
