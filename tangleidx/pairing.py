"""Pair the BVH files of a capture folder into two-character clips.

In: a capture folder (searched recursively) and optional explicit pairs of file paths.
Out: ``list[ClipSource]`` (``tangleidx.sources.ClipSource``), one per clip, with absolute paths;
no file is read here beyond an optional ``pairs.csv`` manifest; a file without a partner is
named to the ``warn`` callback. Errors are :class:`~tangleidx.errors.PairingError`. The three
ways files pair (manifests, the ``_A``/``_B`` suffix convention, explicit pairs) and their
order: docs/CLI.md ("Pairing") and docs/MODULES.md ("pairing").
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from .errors import PairingError
from .sources import ClipSource

MANIFEST_NAME = "pairs.csv"
MANIFEST_COLUMNS = ("name", "file_a", "file_b")

# Suffix convention: stem ends in _<role>. Role letters pair with letters, digits with digits.
_SUFFIX = re.compile(r"^(?P<base>.+)_(?P<role>[AaBb12])$")
_FIRST_ROLES = {"A": "letter", "a": "letter", "1": "digit"}
_SECOND_ROLES = {"B": "letter", "b": "letter", "2": "digit"}
_SEPARATORS = "_-. "
_PARTNER_ROLE = {"A": "B", "a": "b", "1": "2", "B": "A", "b": "a", "2": "1"}


def partner_name(path: Path) -> str | None:
    """The file name that would pair with ``path`` by the suffix convention (``shake_A.bvh`` ->
    ``shake_B.bvh``), or None when its name does not follow the convention."""
    m = _SUFFIX.match(path.stem)
    if m is None:
        return None
    return f"{m['base']}_{_PARTNER_ROLE[m['role']]}{path.suffix}"


def _missing_partner(path: Path) -> str | None:
    """:func:`partner_name` of ``path`` when no such file is beside it, else None."""
    partner = partner_name(path)
    return partner if partner is not None and not (path.parent / partner).exists() else None


def common_stem(file_a: str | os.PathLike, file_b: str | os.PathLike) -> str:
    """Clip name for an explicit pair of files.

    The longest common prefix of the two file stems, cut back to a word boundary and stripped of
    trailing separators (``_ - . space``): ``hug_A``/``hug_B`` -> ``hug``,
    ``fight_left``/``fight_right`` -> ``fight``. When that leaves nothing, or the stems share no
    whole word (``18_02``/``19_02``), the name is ``<stem_a>+<stem_b>`` (``18_02+19_02``).
    """
    a, b = Path(file_a).stem, Path(file_b).stem
    n = 0
    while n < min(len(a), len(b)) and a[n] == b[n]:
        n += 1
    prefix = a[:n]
    if n < len(a) and n < len(b):
        # The prefix stops inside a word unless it ends with (or both stems continue with) a separator.
        at_boundary = (prefix and prefix[-1] in _SEPARATORS) or (a[n] in _SEPARATORS and b[n] in _SEPARATORS)
        if not at_boundary:
            cut = max(prefix.rfind(c) for c in _SEPARATORS)
            prefix = prefix[: cut + 1] if cut >= 0 else ""
    elif n < max(len(a), len(b)):
        # One stem is a prefix of the other: it must end where the longer one has a separator.
        longer = a if len(a) > len(b) else b
        if longer[n] not in _SEPARATORS:
            cut = max(prefix.rfind(c) for c in _SEPARATORS)
            prefix = prefix[: cut + 1] if cut >= 0 else ""
    prefix = prefix.rstrip(_SEPARATORS)
    if not prefix or a == b:
        return f"{a}+{b}" if a != b else a
    return prefix


def _is_hidden(relative: Path) -> bool:
    return any(part.startswith(".") for part in relative.parts)


def _scan(root: Path) -> tuple[list[Path], list[Path]]:
    """All .bvh files and pairs.csv manifests under ``root`` (sorted, hidden entries skipped)."""
    bvh, manifests = [], []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in sorted(filenames):
            if name.startswith("."):
                continue
            path = Path(dirpath) / name
            if name.lower().endswith(".bvh"):
                bvh.append(path.resolve())
            elif name == MANIFEST_NAME:
                manifests.append(path)
    return bvh, manifests


def _prefix(folder: Path, root: Path) -> str:
    rel = folder.relative_to(root).as_posix()
    return "" if rel == "." else rel + "/"


def _read_manifest(manifest: Path, root: Path) -> list[tuple[str, Path, Path, str]]:
    """Rows of one manifest as (clip name, file_a, file_b, where) with absolute, existing paths."""
    folder = manifest.parent
    prefix = _prefix(folder, root)
    try:
        text = manifest.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise PairingError(f"cannot read the manifest: {exc}", manifest) from None
    rows = csv.reader(text.splitlines())
    header: dict[str, int] | None = None
    out = []
    for line_no, row in enumerate(rows, start=1):
        cells = [c.strip() for c in row]
        if not any(cells) or cells[0].startswith("#"):
            continue
        where = f"{manifest}:{line_no}"
        if header is None:
            lowered = [c.lower() for c in cells]
            missing = [c for c in MANIFEST_COLUMNS if c not in lowered]
            if missing:
                raise PairingError(
                    f"header row must name the columns name,file_a,file_b; missing {','.join(missing)} "
                    f"(got {','.join(cells)!s})", where)
            header = {c: lowered.index(c) for c in MANIFEST_COLUMNS}
            continue
        if len(cells) <= max(header.values()):
            raise PairingError(f"expected {max(header.values()) + 1} cells (name,file_a,file_b), got {len(cells)}",
                               where)
        name, file_a, file_b = (cells[header[c]] for c in MANIFEST_COLUMNS)
        for column, value in (("name", name), ("file_a", file_a), ("file_b", file_b)):
            if not value:
                raise PairingError(f"empty {column}", where)
        paths = []
        for column, value in (("file_a", file_a), ("file_b", file_b)):
            path = Path(value)
            path = (path if path.is_absolute() else folder / path).resolve()
            if not path.is_file():
                raise PairingError(f"{column} {value!r} does not exist (paths are relative to {folder})", where)
            paths.append(path)
        out.append((prefix + name, paths[0], paths[1], where))
    if header is None:
        raise PairingError("empty manifest: expected a header row name,file_a,file_b", manifest)
    return out


def _resolve_explicit(path: str | os.PathLike, root: Path) -> Path:
    p = Path(path).expanduser()
    candidates = [p] if p.is_absolute() else [root / p, Path.cwd() / p]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    looked = " or ".join(str(c) for c in candidates)
    raise PairingError(f"--pair file not found (looked for {looked})", path)


def find_pairs(
    capture_dir: str | os.PathLike,
    explicit_pairs: Iterable[Sequence[str | os.PathLike]] = (),
    warn: Callable[[str], None] | None = None,
) -> list[ClipSource]:
    """Pair the BVH files of ``capture_dir`` (see the module docstring for the rules).

    ``explicit_pairs``: ``(file_a, file_b)`` tuples (``--pair``). ``warn`` receives one line per
    file that has no partner (None: not reported); such files are left out. Returns the clips in the order
    manifests (row order), suffix convention (sorted by name), explicit pairs (given order).
    Raises ``PairingError``.
    """
    root = Path(capture_dir).expanduser()
    if not root.exists():
        raise PairingError("capture folder does not exist", root)
    if not root.is_dir():
        raise PairingError("not a folder (give the folder that holds the .bvh files)", root)
    root = root.resolve()
    bvh_files, manifests = _scan(root)

    clips: list[tuple[int, ClipSource]] = []   # (source rank: 0 manifest, 1 suffix, 2 explicit, clip)
    names: dict[str, str] = {}       # clip name -> where it was defined
    owner: dict[Path, str] = {}      # file -> clip name that uses it

    def add(name: str, file_a: Path, file_b: Path, where: str, rank: int) -> None:
        if name in names:
            raise PairingError(f"duplicate clip name {name!r} (also from {names[name]}); "
                               "name the pairs in pairs.csv to tell them apart", where)
        if file_a == file_b:
            raise PairingError(f"clip {name!r} uses the same file twice: {file_a}", where)
        for f in (file_a, file_b):
            if f in owner:
                raise PairingError(f"file {f} is in two pairs: {owner[f]!r} and {name!r}", where)
        names[name] = where
        owner[file_a] = owner[file_b] = name
        clips.append((rank, ClipSource(name, file_a, file_b)))

    for manifest in manifests:
        for name, file_a, file_b, where in _read_manifest(manifest, root):
            add(name, file_a, file_b, where, 0)

    for k, pair in enumerate(explicit_pairs, start=1):
        pair = tuple(pair)
        if len(pair) != 2:
            raise PairingError(f"--pair takes exactly two files, got {len(pair)}")
        file_a, file_b = (_resolve_explicit(p, root) for p in pair)
        add(common_stem(file_a, file_b), file_a, file_b, f"--pair {pair[0]} {pair[1]}", 2)

    # Suffix convention over the files nobody has claimed yet.
    groups: dict[tuple[str, str], dict[str, list[Path]]] = {}
    loose: list[Path] = []
    for path in bvh_files:
        if path in owner:
            continue
        m = _SUFFIX.match(path.stem)
        role = m["role"] if m else None
        if role in _FIRST_ROLES:
            key, slot = (_prefix(path.parent, root) + m["base"], _FIRST_ROLES[role]), "first"
        elif role in _SECOND_ROLES:
            key, slot = (_prefix(path.parent, root) + m["base"], _SECOND_ROLES[role]), "second"
        else:
            loose.append(path)
            continue
        groups.setdefault(key, {"first": [], "second": []})[slot].append(path)

    found: list[tuple[str, Path, Path]] = []
    for (name, _family), slots in sorted(groups.items()):
        first, second = slots["first"], slots["second"]
        if len(first) > 1 or len(second) > 1:
            files = ", ".join(p.name for p in first + second)
            raise PairingError(f"ambiguous pair {name!r}: {files} (rename them or list the pair in pairs.csv)",
                               first[0].parent)
        if first and second:
            found.append((name, first[0], second[0]))
        else:
            loose.extend(first + second)
    for name, file_a, file_b in found:
        add(name, file_a, file_b, f"{file_a.parent}", 1)

    if not clips:
        if not bvh_files:
            raise PairingError("no .bvh files in the capture folder", root)
        shown = ", ".join(str(p.relative_to(root)) for p in sorted(loose)[:3])
        more = f" and {len(loose) - 3} more" if len(loose) > 3 else ""
        files = f"{len(bvh_files)} .bvh file{'s' if len(bvh_files) != 1 else ''}"
        partners = [(p, _missing_partner(p)) for p in sorted(loose)]
        if all(q is not None for _, q in partners):   # every file follows the convention: name the missing ones
            missing = ", ".join(f"{p.relative_to(root)} has no partner ({q} is missing)" for p, q in partners[:3])
            raise PairingError(f"no pairs among {files}: {missing}{more}", root)
        raise PairingError(
            f"no pairs among {files} ({shown}{more}): name them <name>_A.bvh and "
            "<name>_B.bvh, list them in pairs.csv, or give --pair A.bvh B.bvh", root)
    for path in sorted(loose) if warn is not None else ():
        partner = _missing_partner(path)
        warn(f"{path}: no partner file ({partner} is missing)" if partner else
             f"{path}: no partner file (expected <name>_A.bvh with <name>_B.bvh, _a/_b or _1/_2)")
    # Stable sort: manifests, then the suffix convention, then explicit pairs.
    return [clip for _rank, clip in sorted(clips, key=lambda rc: rc[0])]
