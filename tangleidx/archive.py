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

from .errors import IndexFileError, InputError, RefError, TangleIdxError
from .index import ClipRecord, Index, IndexParams, open_index
from .refs import Query, parse_ref, resolve_ref
from .search import Hit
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
        raise IndexFileError("no index files (*.h5) in the folder", folder)
    return found


def _listed_indexes(list_file: Path) -> list[Path]:
    """The index files or folders named in a text file, one per line (relative to its folder;
    blank lines and lines starting with '#' skipped)."""
    try:
        text = list_file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise IndexFileError("neither an index (HDF5) nor a text file listing indexes", list_file) from None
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
            raise IndexFileError(f"line {line_no}: no such index file or folder: {entry}", list_file)
        elif not _is_index_file(path):
            raise IndexFileError(f"line {line_no}: {entry} is not an index file (*.h5) or folder", list_file)
        else:
            out.append(path)
    if not out:
        raise IndexFileError("lists no index file", list_file)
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
            raise IndexFileError(f"given twice (also as {seen[key]})", path)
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
    ``row`` in its member), the member it comes from (None for a pair of files), the clip's
    name inside that member, and ``own``: (member, clip) of the clip the frame belongs to (for
    a pair of files, the indexed clip whose two files have the same contents, else None)."""

    query: Query
    member: int | None
    clip_in_member: str | None
    own: tuple[int, str] | None = None      # (member, clip) the frame belongs to (a pair: same files)


@dataclass(frozen=True)
class ArchiveHit(Hit):
    """One result: the :class:`~tangleidx.search.Hit` fields (``clip`` as the archive names
    it, ``row`` in its own index) and the ``index`` file it comes from."""

    index: str
    member: int
    frame_time: float | None = None


def _in_name_order(clips: Sequence[ClipRecord]) -> bool:
    names = [c.name for c in clips]
    return all(a < b for a, b in zip(names, names[1:]))


class Archive:
    """The members named by :func:`index_paths` ``(specs)``, opened one at a time.

    Opening reads each member's clip table and parameters (not its frames); IndexFileError for a
    member that is not a usable index, InputError when members differ in threshold.
    ``client``: a ``distributed.Client`` (:func:`tangleidx.cluster.connect`); the members are
    then searched, and REFs naming their clips resolved, on its workers (set it any time).
    """

    def __init__(self, specs: Sequence[str | os.PathLike], *, keep_open: bool = False, client=None):
        paths = index_paths(specs)
        labels = _labels(paths)
        members = []
        opened: dict[int, Index] = {}       # the last one (every one with keep_open) stays open
        try:
            for i, (path, label) in enumerate(zip(paths, labels)):
                idx = open_index(path)
                members.append(Member(path=path, label=label, params=idx.params, clips=tuple(idx.clips),
                                      n_frames=idx.n_frames, name_ordered=_in_name_order(idx.clips)))
                if not keep_open:
                    for other in opened.values():
                        other.close()
                    opened.clear()
                opened[i] = idx
        except BaseException:
            for other in opened.values():
                other.close()
            raise
        thresholds = {m.params.threshold for m in members}
        if len(thresholds) > 1:
            for other in opened.values():
                other.close()
            shown = ", ".join(f"{m.params.threshold:g} in {m.path}" for m in members)
            raise InputError(f"the indexes were built with different thresholds ({shown}): their "
                             f"similarities do not compare; rebuild them with one --threshold")
        self.members: list[Member] = members
        self.keep_open = keep_open
        self.client = client
        self._open: dict[int, Index] = opened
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
        self._records = [{c.name: c for c in m.clips} for m in members]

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
        """(member, name in member) of the clip the archive calls ``name``; RefError
        when no clip is named so (or the bare name of clips in several members)."""
        found = self._by_display.get(name)
        if found is not None:
            return found
        owners = self._owners.get(name, [])
        if len(owners) > 1:
            shown = ", ".join(self.clip_name(i, name) for i in owners)
            raise RefError(f"clip {name!r} is in {len(owners)} indexes: name one of {shown}")
        close = difflib.get_close_matches(name, list(self._by_display), n=3, cutoff=0.6)
        hint = f"did you mean {', '.join(close)}? " if close else ""
        names = list(self._by_display)
        shown = ", ".join(names[:6]) + (f", ... ({len(names)} clips)" if len(names) > 6 else "")
        where = self.members[0].path if len(self.members) == 1 else f"the {len(self.members)} indexes"
        raise RefError(f"no clip {name!r} in {where} ({hint}clips: {shown or 'none'})")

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
        except RefError as exc:
            if len(self.members) == 1 or parsed.target.lower().endswith(".bvh"):
                # refs' own message (its hints: nearest names, the pair form for one file)
                resolve_ref(self.index(next(iter(self._open), 0)), parsed.text)
            raise RefError(f"REF {parsed.text!r}: {str(exc)}") from None
        cut = max(parsed.text.rfind(":"), parsed.text.rfind("@"))
        return member, clip + parsed.text[cut:]

    def _resolved(self, member: int | None, text: str, own_text: str, skeleton_map, found=None) -> ArchiveQuery:
        """The ArchiveQuery of REF ``text`` (``own_text`` as its member reads it): resolved
        here, or ``found`` (the Query or error a worker gave)."""
        try:
            if isinstance(found, BaseException):
                raise found
            if found is not None:
                q = found
            elif member is not None and self.client is not None:
                from .cluster import resolve_on_cluster
                q = resolve_on_cluster(self, self.client, {member: [own_text]})[member][0]
                if isinstance(q, BaseException):
                    raise q
            else:
                index = self.index(member if member is not None else next(iter(self._open), 0))
                q = resolve_ref(index, own_text, skeleton_map=skeleton_map)
        except RefError as exc:     # quote the REF as given, not as the member reads it
            if own_text == text:
                raise
            raise RefError(str(exc).replace(repr(own_text), repr(text), 1)) from None
        if member is None:
            own = self._clip_with_files(text)
            own_name = None if own is None else self.clip_name(*own)
            return ArchiveQuery(dataclasses.replace(q, label=text, own_clip=own_name), None, None, own)
        return ArchiveQuery(dataclasses.replace(q, label=text, clip=self.clip_name(member, q.clip),
                                                own_clip=self.clip_name(member, q.clip)),
                            member, q.clip, (member, q.clip))

    def _clip_with_files(self, text: str) -> tuple[int, str] | None:
        """(member, clip) whose two files have the contents of the pair REF ``text`` (in
        either order; the first such), or None."""
        from .sources import file_sha256

        parsed = parse_ref(text, clip_names=self.clip_names() + list(self._owners))
        try:
            shas = {file_sha256(Path(p).expanduser()) for p in parsed.target}
        except OSError:
            return None
        for m, member in enumerate(self.members):
            for c in member.clips:
                if {c.sha256_a, c.sha256_b} == shas:
                    return m, c.name
        return None

    def resolve(self, text: str, skeleton_map=None) -> ArchiveQuery:
        """The query of REF ``text`` (as :func:`tangleidx.refs.resolve_ref`; CLIP may be any
        name :meth:`clip_name` gives)."""
        member, own = self._target(str(text).strip())
        return self._resolved(member, str(text).strip(), own, skeleton_map)

    def resolve_many(self, texts: Sequence[str], skeleton_map=None) -> list[ArchiveQuery | TangleIdxError]:
        """:meth:`resolve` of every REF, each member opened once (REFs grouped by member; on a
        cluster, one task per member, all at once); a bad REF gives its error in its place."""
        out: list[ArchiveQuery | TangleIdxError | None] = [None] * len(texts)
        groups = self._grouped_targets(texts, out)
        remote: dict[int, list] = {}
        if self.client is not None:
            from .cluster import resolve_on_cluster
            remote = resolve_on_cluster(self, self.client, {m: [own for _, own in g] for m, g in groups
                                                            if m is not None})
        for member, group in groups:
            for i, (pos, own) in enumerate(group):
                try:
                    found = remote[member][i] if member in remote else None
                    out[pos] = self._resolved(member, str(texts[pos]).strip(), own, skeleton_map, found)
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
        merge order (and left out where none could come first), so the result stays exact.
        """
        run = _Rounds(self, list(queries), k, min_similarity, exclude_own_clip,
                      dict(k=int(k), swap=swap, mirror=mirror, **options))
        run.rounds((True, False))
        return run.found

    def query(self, texts: Sequence[str], skeleton_map=None, k: int = 10, swap: bool = False,
              mirror: bool = False, min_similarity: float | None = None, exclude_own_clip: bool = False,
              **options) -> list[tuple[ArchiveQuery | TangleIdxError, list[ArchiveHit] | None]]:
        """:meth:`resolve_many` and :meth:`search` of REFs ``texts`` in one go: (query, hits) for
        each, or (its TangleIdxError, None). In this process each member is then loaded at most
        twice (its REFs resolved and searched in it at once, then the others' searches); on a
        cluster as :meth:`search`."""
        search_args = dict(k=int(k), swap=swap, mirror=mirror, **options)
        if self.client is not None:
            resolved = self.resolve_many(texts, skeleton_map)
            good = [r for r in resolved if not isinstance(r, TangleIdxError)]
            hits = iter(self.search(good, k, swap, mirror, min_similarity, exclude_own_clip, **options))
            return [(r, None) if isinstance(r, TangleIdxError) else (r, next(hits)) for r in resolved]
        resolved: list = [None] * len(texts)
        first_done: list[int] = []
        run = _Rounds(self, resolved, k, min_similarity, exclude_own_clip, search_args)

        def searched_here(positions: list[int]) -> None:     # round one, in the member open now
            for pos in positions:
                if not isinstance(resolved[pos], TangleIdxError):
                    here = resolved[pos].member
                    if here is None:         # a pair of files: the member open now goes first
                        here = run.first_of[pos] = next(iter(self._open), 0)
                    run.search_in(here, pos)
                    first_done.append(pos)

        for member, group in self._grouped_targets(texts, resolved):
            for pos, own in group:
                try:
                    resolved[pos] = self._resolved(member, str(texts[pos]).strip(), own, skeleton_map)
                except TangleIdxError as exc:
                    resolved[pos] = exc
            searched_here([pos for pos, _ in group])
        run.done_first = set(first_done)
        run.rounds((False,))
        return [(r, None) if isinstance(r, TangleIdxError) else (r, run.found[i]) for i, r in enumerate(resolved)]

    def _grouped_targets(self, texts, out: list):
        """[(member or None, [(position, REF as the member reads it)])] for REFs ``texts``, the
        member open now first and pairs of files last; a REF that names no clip has its error
        put in ``out`` at its position."""
        groups: dict[int | None, list[tuple[int, str]]] = {}
        for pos, text in enumerate(texts):
            try:
                member, own = self._target(str(text).strip())
            except TangleIdxError as exc:
                out[pos] = exc
                continue
            groups.setdefault(member, []).append((pos, own))
        opened = next(iter(self._open), None)
        order = sorted(groups, key=lambda m: (m is None, m != opened, -1 if m is None else m))
        return [(m, groups[m]) for m in order]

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

    def archive_hit(self, member: int, hit) -> ArchiveHit:
        """The :class:`ArchiveHit` of a :class:`~tangleidx.search.Hit` of member ``member``."""
        record = self._records[member].get(hit.clip)
        return ArchiveHit(row=hit.row, clip=self.clip_name(member, hit.clip), frame=hit.frame, time=hit.time,
                          similarity=hit.similarity, distance=hit.distance, index=str(self.members[member].path),
                          member=member, frame_time=None if record is None else record.frame_time)

    def merge(self, a: Sequence[ArchiveHit], b: Sequence[ArchiveHit], k: int) -> list[ArchiveHit]:
        """The first k of two members' hit lists in the archive's order."""
        return sorted([*a, *b], key=self._key)[:k]


class _Rounds:
    """The two rounds of :meth:`Archive.search` over ``queries`` (ArchiveQuery or
    TangleTable; positions holding an error are left out): each query in its first member,
    then in the others above the k-th best so far. ``found[i]``: query i's hits so far."""

    def __init__(self, archive: Archive, queries: list, k: int, min_similarity, exclude_own_clip: bool,
                 search_args: dict):
        self.archive, self.queries, self.k = archive, queries, int(k)
        self.min_similarity, self.exclude_own_clip, self.search_args = min_similarity, exclude_own_clip, search_args
        self.found: list[list[ArchiveHit]] = [[] for _ in queries]
        self.done_first: set[int] = set()
        self.first_of: dict[int, int] = {}
        self._default = next(iter(archive._open), 0)

    def _live(self) -> list[int]:
        return [i for i, q in enumerate(self.queries) if isinstance(q, (ArchiveQuery, TangleTable))]

    def first(self, qi: int) -> int:
        """The member query qi is searched in first (its REF's; else set, or the one open at the start)."""
        if qi in self.first_of:
            return self.first_of[qi]
        q = self.queries[qi]
        return q.member if isinstance(q, ArchiveQuery) and q.member is not None else self._default

    def _table(self, qi: int) -> TangleTable:
        q = self.queries[qi]
        return q.query.table if isinstance(q, ArchiveQuery) else q

    def _exclude(self, qi: int, member: int) -> str | None:
        q = self.queries[qi]
        if self.exclude_own_clip and isinstance(q, ArchiveQuery) and q.own is not None and q.own[0] == member:
            return q.own[1]
        return None

    def _floor(self, qi: int, member: int) -> float | None:
        found, floor = self.found[qi], self.min_similarity
        if len(found) < self.k:
            return floor
        kth = found[-1]
        s_k = kth.similarity
        if not self.archive._could_tie(member, kth):     # only frames above the k-th can enter
            s_k = float(np.nextafter(s_k, np.inf))
        return s_k if floor is None else max(float(floor), s_k)

    def _take(self, member: int, qi: int, hits) -> None:
        a = self.archive
        self.found[qi] = a.merge(self.found[qi], [a.archive_hit(member, h) for h in hits], self.k)

    def search_in(self, member: int, qi: int) -> None:
        """Query qi in member ``member``, in this process."""
        from .search import search as search_index

        if self.archive.members[member].n_frames == 0:
            return
        hits = search_index(self.archive.index(member), self._table(qi), min_similarity=self._floor(qi, member),
                            exclude_clip=self._exclude(qi, member), **self.search_args)
        self._take(member, qi, hits)

    def rounds(self, which: tuple[bool, ...]) -> None:
        """Round one (True: each query in its first member, unless in ``done_first``) and/or
        two (False: in every other member)."""
        a = self.archive
        live = self._live()
        for first_round in which:
            work = {m: [qi for qi in live if (self.first(qi) == m) == first_round
                        and not (first_round and qi in self.done_first)] for m in range(len(a.members))}
            if a.client is not None:
                from .cluster import search_archive

                jobs = {m: [(qi, self._table(qi), self._exclude(qi, m), self._floor(qi, m)) for qi in qis]
                        for m, qis in work.items() if qis}
                for m, lists in search_archive(a, a.client, jobs, self.search_args).items():
                    for qi, hits in zip(work[m], lists):
                        self._take(m, qi, hits)
                continue
            # A member already loaded goes first: one query's members are each loaded once.
            opened = list(a._open)
            for member in sorted(work, key=lambda m: (m not in opened, m)):
                for qi in work[member]:
                    self.search_in(member, qi)
