"""The `tangleidx evaluate` command: retrieval quality of an index against frame labels.

In: parsed options. Out: the scores (:func:`tangleidx.evaluate.evaluate`) as a table or one
JSON object on stdout; progress on stderr. docs/RETRIEVAL.md.
"""

from __future__ import annotations

from pathlib import Path

import click

from . import output
from .common import epilog, index_argument, open_index, progress_bar
from .exit_codes import EXIT_BAD, EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_OK

METHOD_NAMES = ("topology", "paper", "joints")


def _nth(n: int) -> str:
    """'' for 1, else '2nd ', '3rd ', '11th ', ..."""
    if n == 1:
        return ""
    return f"{n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')} "


def _table(result) -> str:
    blocks = [f"{result.queries} queries (every {_nth(result.every)}labelled frame of each clip, "
              f"own clip excluded), k = {result.k}"]
    for m in result.methods:
        rows = [(s.label, s.queries, f"{s.precision:.3f}", f"{s.average_precision:.3f}") for s in m.labels]
        rows.append(("overall", result.queries, f"{m.precision:.3f}", f"{m.mean_average_precision:.3f}"))
        lines = [f"method {m.method}:",
                 output.aligned(("label", "queries", f"P@{result.k}", "mAP"), rows,
                                right=(False, True, True, True), indent="  ")]
        if m.confusions:
            lines.append("  most frequent confusions (query label -> label of results, share of its results):")
            lines.append(output.aligned(
                ("query label", "result label", "results", "share"),
                [(c.query_label, c.result_label, c.count, f"{c.share:.3f}") for c in m.confusions],
                right=(False, False, True, True), indent="    "))
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


@click.command(epilog=epilog(
    "  tangleidx evaluate eval.h5 eval_bvh/labels.csv",
    "  tangleidx evaluate eval.h5 labels.csv -k 10 --method topology --method joints",
    "  tangleidx evaluate eval.h5 labels.csv --every 5 --format json | jq '.methods[].precision'",
    "",
    "LABELS.csv lines (header 'clip,label' or 'clip,start,end,label' optional, '#' comments):",
    "  CLIP,LABEL             every indexed frame of the clip",
    "  CLIP,START,END,LABEL   its frames START..END (file frames, both included)",
    exits={EXIT_OK: "the scores are printed",
           EXIT_BAD: "bad usage or bad input: a malformed label file, a clip the index does not have, "
                     "not an index, a clip's BVH file moved or changed (--method joints)",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@index_argument
@click.argument("labels_path", metavar="LABELS.csv", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-k", "k", type=click.IntRange(min=1), default=10, show_default=True,
              help="Results per query: precision@k and AP@k.")
@click.option("--method", "methods", type=click.Choice(METHOD_NAMES), multiple=True,
              help="Ranking to score (repeatable) [default: topology]. topology: the graded TangleList "
                   "similarity; paper: the paper's exact measure; joints: the joint-position baseline.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True, metavar="N",
              help="Query every N-th labelled frame of each clip.")
@click.option("--swap", is_flag=True, help="Also match each query with characters A and B exchanged.")
@click.option("--mirror", is_flag=True, help="Also match each query's left/right mirror image.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def evaluate(index_path, labels_path, k, methods, every, swap, mirror, fmt, quiet):
    """Score how well INDEX finds frames of the same label: each labelled frame (every N-th)
    is a query, its own clip left out; prints precision@k and mean average precision per label
    and overall, and the most frequent confusions.
    """
    from tangleidx.evaluate import evaluate as run_evaluation, read_labels

    index = open_index(index_path).load()
    labels = read_labels(labels_path, index)
    with progress_bar("evaluate", "query", quiet=quiet, leave=False) as progress:
        result = run_evaluation(index, labels, k=k, methods=methods or ("topology",), every=every,
                                swap=swap, mirror=mirror, progress=progress)
    if fmt == "json":
        click.echo(output.json_line(result.to_dict()))
    else:
        click.echo(_table(result))


COMMANDS = (evaluate,)
