"""The `tangleidx catalog` command: the index's relationship categories.

In: parsed options. Out: the categories (:func:`tangleidx.catalog.build_catalog`) as a table
or one JSON object on stdout, and with ``-o`` that JSON written to a file. docs/CLI.md,
docs/ALGORITHM.md ("Relationship catalogue").
"""

from __future__ import annotations

from pathlib import Path

import click

from . import output
from .common import epilog, index_argument, open_index
from .exit_codes import EXIT_BAD, EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_OK


def _spans(category, shown: int = 4) -> str:
    parts = [f"{s.clip}:{s.start}-{s.end}" for s in category.spans[:shown]]
    if len(category.spans) > shown:
        parts.append(f"... ({len(category.spans)} spans)")
    return ", ".join(parts) or "-"


def _table(catalog) -> str:
    head = (f"{len(catalog.categories)} categories of {catalog.n_frames} frames "
            f"({catalog.signatures} topology signatures merged at similarity >= {catalog.min_similarity}; "
            f"spans of >= {catalog.min_frames} frames)")
    rows = [(c.id, c.frames, f"{c.share:.3f}", c.medoid, len(c.clips), _spans(c), c.name)
            for c in catalog.categories]
    return head + "\n" + output.aligned(("id", "frames", "share", "medoid", "clips", "spans", "name"), rows,
                                        right=(True, True, True, False, True, False, False))


@click.command(epilog=epilog(
    "  tangleidx catalog samples.h5",
    "  tangleidx catalog samples.h5 --min-similarity 0.9 --min-frames 15",
    "  tangleidx catalog samples.h5 -o catalog.json --format json | jq '.categories[0].medoid'",
    exits={EXIT_OK: "the catalogue is printed (and written with -o)",
           EXIT_BAD: "bad usage or bad input: not an index, a damaged index, -o not writable",
           EXIT_INTERRUPTED: None, EXIT_BROKEN_PIPE: None},
))
@index_argument
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the catalogue as JSON (with each clip's categories over time) here.")
@click.option("--min-similarity", type=click.FloatRange(0.0, 1.0), default=0.8, show_default=True,
              metavar="S", help="Topology groups whose medoids are at least this alike (graded) merge.")
@click.option("--min-frames", type=click.IntRange(min=1), default=10, show_default=True, metavar="N",
              help="List the spans where a clip stays in a category for at least N indexed frames.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def catalog(index_path, out, min_similarity, min_frames, fmt):
    """Group INDEX's frames into relationship categories (frames whose tangles are alike) and
    print them largest first: id, frames and share, a medoid frame REF, clips, the spans where
    a clip stays in the category, and a name from its dominant tangles.
    """
    from tangleidx.catalog import build_catalog

    index = open_index(index_path).load()
    result = build_catalog(index, min_similarity=min_similarity, min_frames=min_frames)
    if out is not None:
        out.write_text(output.json_line(result.to_dict()) + "\n", encoding="utf-8")
    if fmt == "json":
        click.echo(output.json_line(result.to_dict()))
    else:
        click.echo(_table(result))


COMMANDS = (catalog,)
