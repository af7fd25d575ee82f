"""Exceptions raised at the edges of tangleidx.

Every error a user can cause (a bad file, a bad reference, a foreign index) is a
``TangleIdxError`` whose ``str()`` is one line naming the file or value and what is wrong.
The CLI prints that line and exits with status 2; it never shows a traceback for these.
"""

from __future__ import annotations


class TangleIdxError(Exception):
    """Base class: a one-line, user-facing message."""

    def __init__(self, message: str, path: str | None = None):
        self.path = None if path is None else str(path)
        text = " ".join(str(message).split())  # one line, always
        super().__init__(f"{self.path}: {text}" if self.path else text)


class BVHError(TangleIdxError):
    """A BVH file is truncated, malformed or holds values that are not finite numbers."""


class SkeletonError(TangleIdxError):
    """A skeleton cannot be mapped onto the canonical body graph."""


class PairingError(TangleIdxError):
    """Two files cannot form a pair (frame times differ, partner missing, bad manifest)."""


class IndexFileError(TangleIdxError):
    """An index file is missing, not HDF5, foreign, of another version, or damaged."""


class RefError(TangleIdxError):
    """A frame reference (CLIP:FRAME, CLIP@SECONDS, A.bvh,B.bvh:FRAME) is malformed or unknown."""


class InputError(TangleIdxError):
    """Array input to the library has the wrong shape or non-finite values."""


class DescriptorError(TangleIdxError):
    """A frame's tangle is beyond what the descriptor handles (more minimal subtangles than
    ``tanglelist.MAX_SUBTANGLES``)."""


# The names before 0.2 (they needed an underscore not to shadow the built-ins); kept for a release.
IndexError_ = IndexFileError
ReferenceError_ = RefError
