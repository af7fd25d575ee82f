"""The index operands shared by query, show and info: ``INDEX`` and ``--index`` (repeatable).

In: the command's positional operands and its ``--index`` values. Out: a
:class:`tangleidx.archive.Archive` of every index named (a file, a folder of ``.h5`` files, or a
text file listing them) and the operands left (REF).
"""

from __future__ import annotations

from pathlib import Path

import click

INDEX_HELP = ("An index to search; repeatable. Also a folder (its *.h5 files) or a text file listing "
              "index files, one per line. Clips whose name is in several indexes are named "
              "INDEXSTEM/CLIP.")


def index_option(f):
    """The repeatable ``--index`` option (values in ``indexes``)."""
    return click.option("--index", "indexes", multiple=True, metavar="INDEX",
                        type=click.Path(path_type=Path), help=INDEX_HELP)(f)


def scheduler_option(f):
    """``--scheduler``: search the indexes on a Dask cluster's workers."""
    return click.option("--scheduler", metavar="ADDRESS",
                        help="Search each index on a worker of this Dask cluster (tcp://HOST:PORT, or "
                             "local:N), which keeps it loaded between queries; only the top k of each "
                             "come back. Needs tangleidx[dask]; the workers read the index files at the "
                             "same paths.")(f)


def use_scheduler(ctx: click.Context, archive, scheduler: str | None) -> None:
    """Connect ``archive`` to the cluster at ``scheduler`` for the rest of the command."""
    if scheduler is not None:
        from tangleidx.cluster import connect
        archive.client = ctx.with_resource(connect(scheduler))


def open_archive(operands: tuple[str, ...], indexes: tuple[Path, ...], rest: int):
    """(Archive, the last ``rest`` operands). Without ``--index`` the first operand is the
    index (``INDEX REF``, as always); with it, every operand before the last ``rest`` is an
    index too. ``rest == 0`` (info): every operand is an index."""
    from tangleidx.archive import Archive

    operands = tuple(operands)
    if rest == 1 and (len(operands) != 2 if not indexes else not operands):
        raise click.UsageError("expected INDEX REF, or REF with --index INDEX (repeatable)")
    if rest == 0 and not operands and not indexes:
        raise click.UsageError("expected INDEX (several: INDEX... or --index INDEX)")
    cut = len(operands) - rest
    return Archive([*indexes, *operands[:cut]]), list(operands[cut:])
