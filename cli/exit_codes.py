"""The exit statuses of `tangleidx`, defined once, and the text that documents them in --help.

In: nothing. Out: the constants every command and the entry point use, and :func:`exit_text`,
the "Exit status:" block of one command's --help (each command names the codes it can end
with, in its own words).
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping

EXIT_OK = 0              # success
EXIT_NOTHING = 1         # ran, but found nothing (query: a REF without a result; graph: no cycle)
EXIT_BAD = 2             # bad usage or bad input (one line on stderr)
EXIT_INTERRUPTED = 130   # Ctrl-C (128 + SIGINT)
EXIT_BROKEN_PIPE = 141   # the reader of stdout went away (128 + SIGPIPE)
EXIT_TERMINATED = 143    # SIGTERM (128 + SIGTERM), handled like Ctrl-C

MEANING = {
    EXIT_OK: "success",
    EXIT_NOTHING: "ran but found nothing",
    EXIT_BAD: "bad usage or bad input (one line on stderr)",
    EXIT_INTERRUPTED: f"interrupted (Ctrl-C; {EXIT_TERMINATED} for SIGTERM)",
    EXIT_BROKEN_PIPE: "the reader of stdout went away (e.g. '| head'): stopped quietly",
}

# What a command that prints results on stdout and takes no special meaning for 1 can end with.
DEFAULT_EXITS: Mapping[int, str | None] = {EXIT_OK: None, EXIT_BAD: None, EXIT_INTERRUPTED: None,
                                           EXIT_BROKEN_PIPE: None}


def exit_text(codes: Mapping[int, str | None] = DEFAULT_EXITS) -> tuple[str, ...]:
    """The lines of an "Exit status:" block for ``codes`` (code -> meaning; None: the common
    meaning, :data:`MEANING`), in the order given, wrapped to 80 columns under the meaning."""
    lines = ["Exit status:"]
    for code, meaning in codes.items():
        wrapped = textwrap.wrap(meaning or MEANING[code], width=80 - 7)
        lines.append(f"  {code:<4} {wrapped[0]}")
        lines += ["       " + rest for rest in wrapped[1:]]
    return tuple(lines)


# The overview of `tangleidx --help`: every code, in general words.
EXIT_TEXT = exit_text({
    EXIT_OK: None,
    EXIT_NOTHING: "ran but found nothing (query: a REF had no result; graph: no transition makes a cycle)",
    EXIT_BAD: "bad usage or bad input (unreadable or malformed file, bad REF, foreign or damaged "
              "index, verify found a fault)",
    EXIT_INTERRUPTED: f"interrupted (Ctrl-C; {EXIT_TERMINATED} for SIGTERM); an interrupted build "
                      "leaves the index as it was",
    EXIT_BROKEN_PIPE: None,
})
