"""What the subcommands of `tangleidx` share: one-line errors, stderr lines, --help epilogs,
the INDEX argument and --skeleton-map option, opening an index, progress bars.

In: messages, option values, the library's progress callbacks. Out: lines on stderr,
click decorators, an opened :class:`tangleidx.index.Index`. The library is imported inside
the functions so that ``tangleidx --help`` stays fast.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

import click

from .exit_codes import DEFAULT_EXITS, EXIT_BAD, EXIT_INTERRUPTED, EXIT_TERMINATED, exit_text

# ------------------------------------------------------------------------------- messages


def epilog(*lines: str, exits: Mapping[int, str | None] | tuple[str, ...] = DEFAULT_EXITS) -> str:
    """A --help epilog: the given lines (an empty string starts a new block; the first block is
    titled 'Examples:'), then the command's exit codes (``exits``: code -> meaning, None for the
    common one, see :func:`.exit_codes.exit_text`; or the block's lines); every block is laid out
    verbatim (click's \\b)."""
    blocks: list[list[str]] = [[]]
    for line in lines:
        if line == "":
            blocks.append([])
        else:
            blocks[-1].append(line)
    blocks = [b for b in blocks if b]
    if blocks:
        blocks[0].insert(0, "Examples:")
    blocks.append(list(exits if isinstance(exits, tuple) else exit_text(exits)))
    return "\n\n".join("\b\n" + "\n".join(b) for b in blocks)


class CLIError(click.ClickException):
    """A one-line error: ``tangleidx: error: <message>`` on stderr, then exit ``exit_code``."""

    def __init__(self, message: str, exit_code: int = EXIT_BAD):
        super().__init__(" ".join(str(message).split()))
        self.exit_code = exit_code

    prefix = "error: "

    def show(self, file=None) -> None:
        click.echo(f"tangleidx: {self.prefix}{self.message}", err=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C raises KeyboardInterrupt, so that the library's clean-up
    (a build leaves the index as it was) is the same for both (:func:`sigterm_raises`)."""


@contextmanager
def sigterm_raises() -> Iterator[None]:
    """Inside the block SIGTERM raises :class:`Terminated` (in the main thread, when SIGTERM
    has its default action; a handler someone else set is left alone)."""
    import signal
    import threading

    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL):
        yield
        return

    def terminated(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Interrupted(CLIError):
    """Ctrl-C: ``tangleidx: interrupted ...`` on stderr, exit 130; SIGTERM (``terminated``):
    ``tangleidx: terminated ...``, exit 143."""

    prefix = ""

    def __init__(self, command: str | None, terminated: bool = False):
        what = "terminated (SIGTERM)" if terminated else "interrupted"
        if command == "build":
            what += " (the index is as it was before this build; run the build again to finish it)"
        super().__init__(what, exit_code=EXIT_TERMINATED if terminated else EXIT_INTERRUPTED)


def warn_line(message: str) -> None:
    """One warning line on stderr (through tqdm, so that a progress bar on screen stays intact)."""
    from tqdm import tqdm

    tqdm.write("tangleidx: warning: " + " ".join(str(message).split()), file=sys.stderr)


def note_line(message: str) -> None:
    click.echo("tangleidx: " + " ".join(str(message).split()), err=True)


# ------------------------------------------------------------------------- shared options

index_argument = click.argument("index_path", metavar="INDEX",
                                type=click.Path(dir_okay=False, path_type=Path))

REF_MAP_HELP = "Joint name mapping for A.bvh,B.bvh REFs (as for build)."


def skeleton_map_option(help: str = REF_MAP_HELP, must_exist: bool = True):
    """The ``--skeleton-map FILE`` option (a TOML or JSON joint name map)."""
    return click.option("--skeleton-map", metavar="FILE", help=help,
                        type=click.Path(exists=must_exist, dir_okay=False, path_type=Path))


class LibraryDefault(click.Option):
    """An option whose ``default`` is a function returning the library's default: called only
    when the value is needed (the command runs, or its --help shows it), so ``tangleidx --help``
    does not import the library, and the CLI holds no copy of the value."""

    def get_default(self, ctx, call: bool = True):
        return super().get_default(ctx, call=True)


# ----------------------------------------------------------------------------- the library

def open_index(index_path):
    """The index at ``index_path`` (IndexFileError, one line, when it is not one)."""
    from tangleidx.index import open_index as open_

    return open_(index_path)


@contextmanager
def progress_bar(desc: str, unit: str, quiet: bool = False, leave: bool = True,
                 unit_scale: bool = False) -> Iterator[Callable[[int, int], None]]:
    """A tqdm bar on stderr (shown on a terminal only, never with ``quiet``), as the
    ``progress(done, total)`` callback the library's long calls take. The bar starts with the
    first call: a call with nothing to do (a rebuild that reuses every clip) shows none."""
    from tqdm import tqdm

    bar = None

    def update(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, unit=unit, unit_scale=unit_scale, desc=desc, leave=leave, file=sys.stderr,
                       disable=True if quiet else None, dynamic_ncols=True)
        if total != bar.total:
            bar.total = total
            bar.refresh()
        if done != bar.n:
            bar.update(done - bar.n)

    try:
        yield update
    finally:
        if bar is not None:
            bar.close()
