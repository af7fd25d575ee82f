"""The exit statuses of `tangleidx`, defined once, and the text that documents them in --help.

In: nothing. Out: the constants every command and the entry point use.
"""

from __future__ import annotations

EXIT_OK = 0              # success
EXIT_NOTHING = 1         # ran, but found nothing (query: a REF without a result)
EXIT_BAD = 2             # bad usage or bad input (one line on stderr)
EXIT_INTERRUPTED = 130   # Ctrl-C (128 + SIGINT)
EXIT_BROKEN_PIPE = 141   # the reader of stdout went away (128 + SIGPIPE)

EXIT_TEXT = (
    "Exit status:",
    f"  {EXIT_OK}    success",
    f"  {EXIT_NOTHING}    ran but found nothing (query: some REF had no result at or above",
    "       --min-similarity; the others are still printed)",
    f"  {EXIT_BAD}    bad usage or bad input (unreadable or malformed file, bad REF,",
    "       foreign or damaged index, verify found a fault)",
    f"  {EXIT_INTERRUPTED}  interrupted (Ctrl-C); an interrupted build leaves the index as it was",
)
