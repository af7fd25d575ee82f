"""The docs' statements about the samples and the command set hold: the counts of clips and
frames that README.md and docs/ state for sample_bvh/ are those of sample_bvh/, and docs/CLI.md
documents every subcommand of the `tangleidx` click group (the list comes from the group, so
a new command without its section fails here).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# The docs that describe the samples as they are now (PERFORMANCE*.md record past runs).
DOCS = [REPO / "README.md", *(REPO / "docs" / name for name in ("CLI.md", "SAMPLES.md", "MOTION_GRAPH.md",
                                                                 "VIZ.md", "ALGORITHM.md"))]
WORDS = {w: n for n, w in enumerate("zero one two three four five six seven eight nine ten eleven twelve "
                                    "thirteen fourteen fifteen sixteen seventeen eighteen nineteen twenty".split())}


def _number(text: str) -> int:
    return int(text) if text.isdigit() else WORDS[text.lower()]


def _frames(path: Path) -> int:
    m = re.search(rb"^\s*Frames:\s*(\d+)", path.read_bytes(), re.MULTILINE)
    assert m, path
    return int(m.group(1))


@pytest.fixture(scope="module")
def samples() -> dict[str, int]:
    """clip name -> frames (the common prefix of the two files) of sample_bvh/."""
    out = {}
    for a in sorted((REPO / "sample_bvh").glob("*_A.bvh")):
        b = a.with_name(a.name[:-len("_A.bvh")] + "_B.bvh")
        assert b.is_file(), b
        out[a.name[:-len("_A.bvh")]] = min(_frames(a), _frames(b))
    assert out
    return out


def _statements(pattern: str) -> list[tuple[str, re.Match]]:
    found = []
    for doc in DOCS:
        if doc.is_file():
            text = doc.read_text(encoding="utf-8")
            found += [(f"{doc.name}: {m.group(0)!r}", m) for m in re.finditer(pattern, text, re.IGNORECASE)]
    return found


def test_the_docs_count_the_samples_as_they_are(samples):
    n_clips, n_frames = len(samples), sum(samples.values())
    checked = 0
    # a build summary of the samples: "samples.h5: 9 clips, 734 frames (9 indexed; 734 frames described"
    for where, m in _statements(r"samples\.h5: (\d+) clips?, (\d+) frames \((\d+) indexed; (\d+) frames described"):
        assert [int(g) for g in m.groups()] == [n_clips, n_frames, n_clips, n_frames], where
        checked += 1
    # the clip list after an unknown clip in samples.h5: "... (9 clips))"
    for where, m in _statements(r"in samples\.h5 \(did you mean [^()]*\((\d+) clips\)\)"):
        assert int(m.group(1)) == n_clips, where
        checked += 1
    # words: "holds nine synthetic two-person clips", "all nine pairs", "The nine pairs"
    number = "|".join(WORDS) + r"|\d+"
    for where, m in _statements(rf"\b({number}) (?:synthetic two-person clips|pairs\s+take|sample clips)"):
        assert _number(m.group(1)) == n_clips, where
        checked += 1
    for where, m in _statements(rf"# all ({number}) pairs"):
        assert _number(m.group(1)) == n_clips, where
        checked += 1
    # the motion graph's table: "| clips / frames | 9 / 734 (all indexed) |"
    for where, m in _statements(r"clips / frames \| (\d+) / (\d+)"):
        assert (int(m.group(1)), int(m.group(2))) == (n_clips, n_frames), where
        checked += 1
    assert checked >= 7      # the statements above exist (a reworded doc must be re-checked here)


def test_the_samples_table_lists_every_clip_with_its_frames(samples):
    text = (REPO / "docs" / "SAMPLES.md").read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| `([a-z_]+)` \| (\d+) \|", text, re.MULTILINE))
    assert {name: int(n) for name, n in rows.items()} == samples


def test_cli_md_documents_every_subcommand():
    from tangleidx_cli.main import main

    commands = sorted(main.commands)
    text = (REPO / "docs" / "CLI.md").read_text(encoding="utf-8")
    headings = sorted(re.findall(r"^## `tangleidx (\w+)", text, re.MULTILINE))
    table = sorted(re.findall(r"^\| `tangleidx (\w+)", text, re.MULTILINE))
    assert headings == commands, "docs/CLI.md: one '## `tangleidx COMMAND ...`' section per command"
    assert table == commands, "docs/CLI.md: one row per command in the table at the top"
    said = re.search(r"\b(\w+) subcommands", text)
    assert said and _number(said.group(1)) == len(commands), said and said.group(0)
