"""Entry point of the `tangleidx` command: build, query, show, info, verify, render, timeline, graph, synth, export,
evaluate, catalog.

In: command-line arguments (and REFs on stdin for ``query INDEX -``). Out: results on stdout;
progress bars, warnings and errors on stderr; the exit status 0 (success), 1 (ran but found
nothing), 2 (bad usage or bad input), 130 (interrupted; 143 for SIGTERM, handled alike), 141
(the reader of stdout went away) (:mod:`.exit_codes`).

This module only parses options, calls the library and formats what comes back (and, before
a sub-command runs, loads numba without its BLAS probe: see
:func:`_load_numba_without_blas_probe`; the executable's entry point :func:`run` also spares
the interpreter its final garbage collection). Every ``TangleIdxError`` becomes one line
``tangleidx: error: <message>`` on stderr and exit status 2.
"""

from __future__ import annotations

import gc
import os
import sys

import click

from . import catalog_commands, commands, eval_commands, export_commands, graph_commands, viz_commands
from .common import CLIError, Interrupted, Terminated, epilog, sigterm_raises
from .exit_codes import EXIT_BROKEN_PIPE, EXIT_TEXT


class _TangleGroup(click.Group):
    """A click group that turns library errors and Ctrl-C into one-line messages and exit codes."""

    def invoke(self, ctx: click.Context):
        from tangleidx.errors import TangleIdxError

        announce = None
        if not {"--help", "-h"} & set(ctx.args):     # the sub-command's own arguments
            _load_numba_without_blas_probe()
            announce = _announce_compiles()
        try:
            with sigterm_raises():         # SIGTERM ends a command as Ctrl-C does, with its message
                return super().invoke(ctx)
        except TangleIdxError as exc:
            raise CLIError(str(exc)) from None
        except KeyboardInterrupt as exc:
            raise Interrupted(ctx.invoked_subcommand, terminated=isinstance(exc, Terminated)) from None
        except BrokenPipeError:
            _quiet_stdout()
            ctx.exit(EXIT_BROKEN_PIPE)
        except OSError as exc:
            # The system refused (missing folder, permission, disk full): one line, like the rest.
            where = exc.filename if exc.filename is not None else ""
            reason = exc.strerror or str(exc)
            raise CLIError(f"{where}: {reason}" if where else reason) from None
        finally:
            if announce is not None:
                announce()


COMPILE_NOTE = "compiling tangleidx's kernels, once, about 20 s (make install does it ahead)"


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _announce_compiles():
    """While a command runs, say on stderr at once when numba starts compiling a tangleidx
    kernel (its on-disk cache is cold: the first run after an install or an edit), so that the
    ~20 s do not look hung. Only for a person at a terminal (progress bars follow the same
    rule); returns the function that removes the listener again."""
    if not _stderr_is_terminal():
        return None
    from tangleidx.warmup import on_compile, stop_listening

    listener = on_compile(lambda: click.echo(f"tangleidx: {COMPILE_NOTE}", err=True))
    return lambda: stop_listening(listener)


def _load_numba_without_blas_probe() -> None:
    """Load numba's array-math module with ``scipy.linalg`` hidden, then un-hide it.

    On first load that module imports ``scipy.linalg`` only to find BLAS for ``np.dot`` and
    the like (about 0.3 s, half of the kernels' first load in every command). No tangleidx
    kernel calls BLAS, so in this process numba is left as it is on a machine without scipy;
    ``scipy.linalg`` itself stays importable. Done only here, in the command's own process,
    never on ``import tangleidx``, so a library user's numba code keeps its BLAS.
    """
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    sys.modules["scipy.linalg"] = None      # makes `import scipy.linalg...` raise ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    except ImportError:
        pass
    finally:
        del sys.modules["scipy.linalg"]


def _quiet_stdout() -> None:
    """The reader of stdout went away (e.g. `| head`): point stdout at /dev/null and stop quietly."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


@click.group(cls=_TangleGroup, epilog=epilog(
    "  tangleidx build sample_bvh -o samples.h5",
    "  tangleidx query samples.h5 headlock:40 -k 5",
    "  tangleidx show samples.h5 headlock:40",
    "  tangleidx info samples.h5",
    "",
    "Run 'tangleidx COMMAND --help' for the options of a command.",
    exits=EXIT_TEXT,
))
@click.version_option(package_name="tangleidx", prog_name="tangleidx",
                      message="%(prog)s %(version)s")
def main() -> None:
    """Index and search two-character close-contact motion capture by how the bodies are
    tangled (Ho & Komura 2009).

    'build' turns a folder of BVH pairs into an HDF5 index of per-frame TangleLists; 'query'
    finds the indexed frames whose tangles are most like a given frame's.
    """


for _command in (*commands.COMMANDS, *viz_commands.COMMANDS, *graph_commands.COMMANDS,
                 *eval_commands.COMMANDS, *export_commands.COMMANDS, *catalog_commands.COMMANDS):
    main.add_command(_command)


def run(args: list[str] | None = None, prog_name: str | None = None) -> None:
    """The ``tangleidx`` executable: :func:`main`, in a process that ends with it.

    When the command is done (it always ends by raising SystemExit), every object still alive
    is moved out of the garbage collector's reach (``gc.freeze``): the interpreter's final
    collection would otherwise walk the hundreds of thousands of objects that numba and its
    loaded kernels leave, about 0.2 s at the end of every command, to free memory that the
    process's exit frees anyway. Exit handlers still run and open files are still closed.
    Only for a process that is about to exit: in-process callers (tests, CliRunner) call
    :func:`main`.
    """
    try:
        main(args, prog_name=prog_name)
    finally:
        gc.freeze()


if __name__ == "__main__":
    run()
