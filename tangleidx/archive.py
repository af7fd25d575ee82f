"""Several index files searched as one archive.

In: index files given as paths, folders of ``.h5`` files or text files listing them
(:func:`index_paths`); REFs (:meth:`Archive.resolve`); query TangleTables. Out: an
:class:`Archive` whose :meth:`Archive.search` gives, for each query, exactly the top k that one
index holding all the members' clips would give (:class:`ArchiveHit` list, best first), and
whose clips are named as in their index, or ``LABEL/CLIP`` when two members hold a clip of that
name (``LABEL``: the member's file stem, with its parent folders when stems collide).

Exact merge. Every member is searched for its own top k (:func:`tangleidx.search.search`: by
similarity, ties by row) and the lists are merged by (similarity descending, clip name, member,
row). An index written by ``tangleidx build`` holds its clips in name order, so within a member
row order is that order and the merged list is the top k of the whole archive under it, which
is the order of one index built from all the clips (its clips sorted by name, ties by row).
When a member's clips are not in name order (an index written by other means) ties go by
(member, row) instead: the order of the members' rows one after the other. Members must share
the subtangle threshold (otherwise their similarities do not compare).

Memory. Only one member's arrays are in memory at a time (``keep_open=False``, the default): a
search goes through the members one after another, each loaded, searched for every query of the
batch, then released before the next. ``keep_open=True`` keeps every member loaded (for many
searches in one process when they fit). A Dask cluster can hold the members instead
(:mod:`tangleidx.cluster`). See docs/CLUSTER.md.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import IndexError_, InputError, ReferenceError_, TangleIdxError
from .index import ClipRecord, Index, IndexParams, open_index
from .refs import Query, parse_ref, resolve_ref
from .tanglelist import TangleTable

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
INDEX_SUFFIXES = (".h5", ".hdf5")


def _is_index_file(path: Path) -> bool:
    """An index (HDF5) rather than a text list: by suffix, else by the HDF5 signature."""
    if path.suffix.lower() in INDEX_SUFFIXES:
        return True
    try:
        with open(path, "rb") as fh:
            return fh.read(len(_HDF5_SIGNATURE)) == _HDF5_SIGNATURE
    except OSError:
        return False


def _folder_indexes(folder: Path) -> list[Path]:
    found = sorted(p for p in folder.iterdir() if p.suffix.lower() in INDEX_SUFFIXES and p.is_file())
    if not found:
        raise IndexError_(f"no index files (*.h5) in the folder", folder)
    return found


def _listed_indexes(list_file: Path) -> list[Path]:
    """The index files or folders named in a text file, one per line (relative to its folder;
    blank lines and lines starting with '#' skipped)."""
    try:
        text = list_file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise IndexError_("neither an index (HDF5) nor a text file listing indexes", list_file) from None
    out: list[Path] = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        entry = line.strip()
        if not entry or entry.startswith("#"):
            continue
        path = Path(entry).expanduser()
        path = path if path.is_absolute() else list_file.parent / path
        if path.is_dir():
            out.extend(_folder_indexes(path))
        elif not path.exists():
            raise IndexError_(f"line {line_no}: no such index file or folder: {entry}", list_file)
        elif not _is_index_file(path):
            raise IndexError_(f"line {line_no}: {entry} is not an index file (*.h5) or folder", list_file)
        else:
            out.append(path)
    if not out:
        raise IndexError_("lists no index file", list_file)
    return out


def index_paths(specs: Sequence[str | os.PathLike]) -> list[Path]:
    """The index files that ``specs`` name, in order: each is an index file, a folder (its
    ``*.h5`` files, sorted by name; not its subfolders) or a text file listing index files or
    folders, one per line. The same file named twice is an error (it would count twice)."""
    out: list[Path] = []
    for spec in specs:
        path = Path(spec).expanduser()
        if path.is_dir():
            out.extend(_folder_indexes(path))
        elif path.is_file() and not _is_index_file(path):
            out.extend(_listed_indexes(path))
        else:
            out.append(path)       # open_index says what is wrong with it, if anything
    if not out:
        raise InputError("no index given")
    seen: dict[Path, Path] = {}
    for path in out:
        key = path.resolve()
        if key in seen:
            raise IndexError_(f"given twice (also as {seen[key]})", path)
        seen[key] = path
    return out


def _labels(paths: Sequence[Path]) -> list[str]:
    """Short unique names of the members: the file stem, with as many parent folders as it
    takes to tell colliding stems apart (``day1/all``, ``day2/all``)."""
    parts = [list(p.resolve().with_suffix("").parts) for p in paths]
    depth = [1] * len(paths)
    while True:
        labels = ["/".join(pp[-d:]) for pp, d in zip(parts, depth)]
        clash = {lab for lab in labels if labels.count(lab) > 1}
        if not clash:
            return labels
        grown = False
        for i, lab in enumerate(labels):
            if lab in clash and depth[i] < len(parts[i]):
                depth[i] += 1
                grown = True
        if not grown:                           # cannot happen for distinct files; be safe
            return [f"{lab}#{i}" for i, lab in enumerate(labels)]


@dataclass(frozen=True)
class Member:
    """One index of an archive: its ``path``, ``label`` (see the module docstring), build
    ``params``, ``clips`` (records, row order), ``n_frames`` and whether its clips are in name
    order (``name_ordered``: true of every index written by ``tangleidx build``)."""

    path: Path
    label: str
    params: IndexParams
    clips: tuple[ClipRecord, ...]
    n_frames: int
    name_ordered: bool


@dataclass(frozen=True)
class ArchiveQuery:
    """A resolved REF: the :class:`~tangleidx.refs.Query` (``clip`` as the archive names it,
    ``row`` in its member), the member it comes from (None for a pair of files) and the clip's
    name inside that member."""

    query: Query
    member: int | None
    clip_in_member: str | None


@dataclass(frozen=True)
class ArchiveHit:
    """One result: the :class:`~tangleidx.search.Hit` fields (``clip`` as the archive names
    it, ``row`` in its own index) and the ``index`` file it comes from."""

    row: int
    clip: str
    frame: int
    time: float
    similarity: float
    distance: float
    index: str
    member: int


def _in_name_order(clips: Sequence[ClipRecord]) -> bool:
    names = [c.name for c in clips]
    return all(a < b for a, b in zip(names, names[1:]))


class Archive:
    """The members named by :func:`index_paths` ``(specs)``, opened one at a time.

    Opening reads each member's clip table and parameters (not its frames); IndexError_ for a
    member that is not a usable index, InputError when members differ in threshold.
    ``client``: a ``distributed.Client`` (:func:`tangleidx.cluster.connect`); the members are
    then searched, and REFs naming their clips resolved, on its workers (set it any time).
    """

    def __init__(self, specs: Sequence[str | os.PathLike], *, keep_open: bool = False, client=None):
        paths = index_paths(specs)
        labels = _labels(paths)
        members = []
        for path, label in zip(paths, labels):
            with open_index(path) as idx:
                members.append(Member(path=path, label=label, params=idx.params, clips=tuple(idx.clips),
                                      n_frames=idx.n_frames, name_ordered=_in_name_order(idx.clips)))
        thresholds = {m.params.threshold for m in members}
        if len(thresholds) > 1:
            shown = ", ".join(f"{m.params.threshold:g} in {m.path}" for m in members)
            raise InputError(f"the indexes were built with different thresholds ({shown}): their "
                             f"similarities do not compare; rebuild them with one --threshold")
        self.members: list[Member] = members
        self.keep_open = keep_open
        self.client = client
        self._open: dict[int, Index] = {}
        owners: dict[str, list[int]] = {}
        for i, m in enumerate(members):
            for c in m.clips:
                owners.setdefault(c.name, []).append(i)
        self._owners = owners
        # Display name -> (member, name in member).
        self._by_display: dict[str, tuple[int, str]] = {}
        for i, m in enumerate(members):
            for c in m.clips:
                self._by_display[self.clip_name(i, c.name)] = (i, c.name)
        self._name_ties = all(m.name_ordered for m in members)

    # -- naming ----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.members)

    @property
    def n_frames(self) -> int:
        return sum(m.n_frames for m in self.members)

    @property
    def params(self) -> IndexParams:
        """The first member's build parameters (all share the threshold)."""
        return self.members[0].params

    def clip_name(self, member: int, clip: str) -> str:
        """How the archive names clip ``clip`` of member ``member``: as is, or ``LABEL/CLIP``
        when another member holds a clip of that name."""
        if len(self._owners.get(clip, ())) > 1:
            return f"{self.members[member].label}/{clip}"
        return clip

    def clip_names(self) -> list[str]:
        return list(self._by_display)

    def locate_clip(self, name: str) -> tuple[int, str]:
        """(member, name in member) of the clip the archive calls ``name``; ReferenceError_
        when no clip is named so (or the bare name of clips in several members)."""
        found = self._by_display.get(name)
        if found is not None:
            return found
        owners = self._owners.get(name, [])
        if len(owners) > 1:
            shown = ", ".join(self.clip_name(i, name) for i in owners)
            raise ReferenceError_(f"clip {name!r} is in {len(owners)} indexes: name one of {shown}")
        close = difflib.get_close_matches(name, list(self._by_display), n=3, cutoff=0.6)
        hint = f"did you mean {', '.join(close)}? " if close else ""
        names = list(self._by_display)
        shown = ", ".join(names[:6]) + (f", ... ({len(names)} clips)" if len(names) > 6 else "")
        where = self.members[0].path if len(self.members) == 1 else f"the {len(self.members)} indexes"
        raise ReferenceError_(f"no clip {name!r} in {where} ({hint}clips: {shown or 'none'})")

    # -- members' arrays ------------------------------------------------------------------
    def index(self, member: int) -> Index:
        """Member ``member`` opened (its arrays read on first use). Without ``keep_open`` the
        member opened before is closed and released first."""
        idx = self._open.get(member)
        if idx is not None:
            return idx
        if not self.keep_open:
            self.release()
        idx = open_index(self.members[member].path)
        self._open[member] = idx
        return idx

    def release(self) -> None:
        """Close every opened member and drop its arrays."""
        for idx in self._open.values():
            idx.close()
        self._open.clear()

    def close(self) -> None:
        self.release()

    def __enter__(self) -> "Archive":
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    # -- REFs ------------------------------------------------------------------------------
    def _target(self, text: str):
        """(member or None, REF text as that member reads it) for REF ``text``."""
        parsed = parse_ref(text, clip_names=self.clip_names() + list(self._owners))
        if isinstance(parsed.target, tuple):
            return None, parsed.text
        try:
            member, clip = self.locate_clip(parsed.target)
        except ReferenceError_ as exc:
            raise ReferenceError_(f"REF {parsed.text!r}: {str(exc)}") from None
        cut = max(parsed.text.rfind(":"), parsed.text.rfind("@"))
        return member, clip + parsed.text[cut:]

    def _resolved(self, member: int | None, text: str, own_text: str, skeleton_map) -> ArchiveQuery:
        try:
            if member is not None and self.client is not None:
                from .cluster import resolve_on_cluster
                q = resolve_on_cluster(self, self.client, member, own_text)
            else:
                index = self.index(member if member is not None else next(iter(self._open), 0))
                q = resolve_ref(index, own_text, skeleton_map=skeleton_map)
        except ReferenceError_ as exc:     # quote the REF as given, not as the member reads it
            if own_text == text:
                raise
            raise ReferenceError_(str(exc).replace(repr(own_text), repr(text), 1)) from None
        if member is None:
            return ArchiveQuery(dataclasses.replace(q, label=text), None, None)
        return ArchiveQuery(dataclasses.replace(q, label=text, clip=self.clip_name(member, q.clip)), member, q.clip)

    def resolve(self, text: str, skeleton_map=None) -> ArchiveQuery:
        """The query of REF ``text`` (as :func:`tangleidx.refs.resolve_ref`; CLIP may be any
        name :meth:`clip_name` gives)."""
        member, own = self._target(str(text).strip())
        return self._resolved(member, str(text).strip(), own, skeleton_map)

    def resolve_many(self, texts: Sequence[str], skeleton_map=None) -> list[ArchiveQuery | TangleIdxError]:
        """:meth:`resolve` of every REF, each member opened once (REFs grouped by member); a
        bad REF gives its error in its place."""
        out: list[ArchiveQuery | TangleIdxError | None] = [None] * len(texts)
        targets: list[tuple[int, int | None, str]] = []
        for pos, text in enumerate(texts):
            try:
                member, own = self._target(str(text).strip())
            except TangleIdxError as exc:
                out[pos] = exc
                continue
            targets.append((pos, member, own))
        opened = next(iter(self._open), None)
        # The member already open first, then the others in order; pairs of files last.
        rank = {m: (0 if m == opened else 1, -1 if m is None else m) for _, m, _ in targets}
        for pos, member, own in sorted(targets, key=lambda t: (t[1] is None, rank[t[1]], t[0])):
            try:
                out[pos] = self._resolved(member, str(texts[pos]).strip(), own, skeleton_map)
            except TangleIdxError as exc:
                out[pos] = exc
        return out        # type: ignore[return-value]

    # -- search ----------------------------------------------------------------------------
    def _key(self, h: ArchiveHit):
        """The archive's order: similarity descending, then (clip name,) member, row."""
        return (-h.similarity, self._by_display[h.clip][1] if self._name_ties else "", h.member, h.row)

    def search(self, queries: Sequence[ArchiveQuery | TangleTable], k: int = 10, swap: bool = False,
               mirror: bool = False, min_similarity: float | None = None,
               exclude_own_clip: bool = False, **options) -> list[list[ArchiveHit]]:
        """For each query, the k frames of the archive most similar to it, best first (see the
        module docstring for the order). ``exclude_own_clip`` leaves out the frames of each
        query's own clip (for an :class:`ArchiveQuery` from the archive); ``options`` go to
        :func:`tangleidx.search.search` as they are.

        Each query is searched first in its own member (its REF's index; the member open now,
        or the first, for a query from elsewhere), and then, in the others, only for frames at or
        above the k-th best similarity found so far (``min_similarity`` of those searches): a
        frame below it cannot enter the top k, and the bound lets a member without close
        matches be passed over almost at once. Frames equal to it are kept and go by the
        merge order, so the result stays exact.
        """
        k = int(k)
        queries = list(queries)
        tables = [q.query.table if isinstance(q, ArchiveQuery) else q for q in queries]
        firsts = self._first_members(queries)
        found: list[list[ArchiveHit]] = [[] for _ in queries]
        search_args = dict(k=k, swap=swap, mirror=mirror, **options)

        def exclude(qi: int, member: int) -> str | None:
            q = queries[qi]
            own = exclude_own_clip and isinstance(q, ArchiveQuery) and q.member == member
            return q.clip_in_member if own else None

        def floor(qi: int, member: int) -> float | None:
            if len(found[qi]) < k:
                return min_similarity
            kth = found[qi][-1]
            s_k = kth.similarity
            if not self._could_tie(member, kth):     # only frames above the k-th can enter
                s_k = float(np.nextafter(s_k, np.inf))
            return s_k if min_similarity is None else max(float(min_similarity), s_k)

        def take(member: int, qi: int, hits) -> None:
            found[qi] = self.merge(found[qi], [self.archive_hit(member, h) for h in hits], k)

        if self.client is not None:
            from .cluster import search_archive

            # Two rounds on the workers: each query in its first member, then in all the others at once.
            for first_round in (True, False):
                work = {m: [qi for qi in range(len(queries)) if (firsts[qi] == m) == first_round]
                        for m in range(len(self.members))}
                jobs = {m: [(tables[qi], exclude(qi, m), floor(qi, m)) for qi in qis] for m, qis in work.items() if qis}
                for m, lists in search_archive(self, self.client, jobs, search_args).items():
                    for qi, hits in zip(work[m], lists):
                        take(m, qi, hits)
            return found

        from .search import search as search_index

        # Two rounds, as on the workers: a member is loaded at most twice (a member already
        # loaded goes first in each round, so one query's members are each loaded once).
        for first_round in (True, False):
            opened = list(self._open)
            for member in sorted(range(len(self.members)), key=lambda m: (m not in opened, m)):
                todo = [qi for qi in range(len(queries)) if (firsts[qi] == member) == first_round]
                if not todo or self.members[member].n_frames == 0:
                    continue
                index = self.index(member)
                for qi in todo:
                    take(member, qi, search_index(index, tables[qi], min_similarity=floor(qi, member),
                                                  exclude_clip=exclude(qi, member), **search_args))
        return found

    def _could_tie(self, member: int, kth: ArchiveHit) -> bool:
        """Whether a frame of ``member`` at the k-th hit's similarity could come before it in
        the merge order (a member whose clips all sort after the k-th hit's cannot)."""
        if not self._name_ties:
            return member < kth.member
        names = self.members[member].clips
        if not names:
            return False
        first = names[0].name          # name-ordered: the smallest
        kth_name = self._by_display[kth.clip][1]
        return (first, member) < (kth_name, kth.member)

    def _first_members(self, queries) -> list[int]:
        """The member each query is searched in first: its REF's, else the one open now, else 0."""
        default = next(iter(self._open), 0)
        return [q.member if isinstance(q, ArchiveQuery) and q.member is not None else default for q in queries]

    def archive_hit(self, member: int, hit) -> ArchiveHit:
        """The :class:`ArchiveHit` of a :class:`~tangleidx.search.Hit` of member ``member``."""
        return ArchiveHit(row=hit.row, clip=self.clip_name(member, hit.clip), frame=hit.frame, time=hit.time,
                          similarity=hit.similarity, distance=hit.distance, index=str(self.members[member].path),
                          member=member)

    def merge(self, a: Sequence[ArchiveHit], b: Sequence[ArchiveHit], k: int) -> list[ArchiveHit]:
        """The first k of two members' hit lists in the archive's order."""
        return sorted([*a, *b], key=self._key)[:k]
