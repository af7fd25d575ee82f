"""The graded similarity and the relative-pose key (issue 18 parts 1-2; docs/ALGORITHM.md §6-7).

Measured on the bundled samples and on the real captures in ../shared/data (skipped with a
reason where absent). The issue's targets for noise robustness are not all met (see the
table in docs/ALGORITHM.md §6): these tests hold what the graded measure does achieve, each
against the paper's measure on the same frames.
"""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import scenes as S  # noqa: E402
import tangleidx  # noqa: E402
from tangleidx.distance import mirrored, similarity_bound, swapped  # noqa: E402
from tangleidx.errors import TangleIdxError  # noqa: E402
from tangleidx.skeleton import load_character  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
if not SHARED.exists():
    SHARED = Path("/work/shared/data")
HELD_FROM = {"headlock": 42, "headlock_b": 42, "front_headlock": 30, "headlock_swapped": 42}   # docs/SAMPLES.md


def _pair(a: Path, b: Path):
    pa, pb = load_character(a).positions, load_character(b).positions
    n = min(len(pa), len(pb))
    return pa[:n], pb[:n]


@pytest.fixture(scope="module")
def sample_tables(samples_dir):
    return {f.name[:-6]: tangleidx.describe(*_pair(f, samples_dir / f"{f.name[:-6]}_B.bvh"))
            for f in sorted(samples_dir.glob("*_A.bvh"))}


def _consecutive(tables, similarity):
    return np.array([tangleidx.similarities(t.take([f]), t, rows=[f + 1], similarity=similarity)[0][0]
                     for t in tables.values() for f in range(t.n_frames - 1)])


def test_consecutive_frames_have_no_cliff_to_zero(sample_tables):
    graded, paper = _consecutive(sample_tables, "graded"), _consecutive(sample_tables, "paper")
    assert len(graded) == 725
    # Paper: a path pair crossing the threshold drops a pair of consecutive frames to 0.
    assert paper.min() == 0.0 and np.percentile(paper, 1) < 0.3
    # Graded: measured 0.514 / 0.135 (docs/ALGORITHM.md §6); the margins below are for the
    # float32 rounding of nothing here (describe is float64): they hold the level reached.
    assert np.percentile(graded, 1) > 0.5
    assert graded.min() > 0.1


def _held_max(tables, a, b):
    ta, tb = tables[a], tables[b]
    rows = np.arange(HELD_FROM[b], tb.n_frames)
    return max(float(tangleidx.similarities(ta.take([f]), tb, rows=rows)[0].max())
               for f in range(HELD_FROM[a], ta.n_frames))


@pytest.mark.parametrize("a", ["headlock_swapped", "front_headlock"])
@pytest.mark.parametrize("b", ["headlock", "headlock_b"])
def test_other_holds_stay_apart_from_the_side_headlock(sample_tables, a, b):
    # Issue 18: <= 0.3 without --swap (measured at most 0.08).
    assert _held_max(sample_tables, a, b) <= 0.3


def test_arm_across_the_neck_against_the_wrapped_arm():
    wrapped = tangleidx.describe(*S.frames(S.arm_around_neck()))
    across = tangleidx.describe(*S.frames(S.arm_in_front_of_neck()))
    assert across.n_elements == 0 or np.abs(across.gli).sum() < np.abs(wrapped.gli).sum()
    s = tangleidx.similarities(across, wrapped)[0][0]
    assert s <= 0.3


def test_pose_follows_swap_and_mirror():
    pa, pb = S.frames(S.hug(), S.arm_around_neck())
    ab, ba = tangleidx.describe(pa, pb), tangleidx.describe(pb, pa)
    assert np.array_equal(swapped(ab).pose, ba.pose)
    mirror = S.mirror_posture
    m = tangleidx.describe(np.stack([mirror(p) for p in pa]), np.stack([mirror(p) for p in pb]))
    # Rounding to 1/64 body height may differ by one step where a distance sits on a boundary.
    assert np.abs(mirrored(ab).pose.astype(int) - m.pose.astype(int)).max() <= 1
    assert tangleidx.similarities(m.take([1]), ab, rows=[1], mirror=True)[0][0] > 0.99


def test_similarity_bound_is_the_paper_bound_without_offset():
    lb, tot = np.array([0.0, 0.3, 2.0, 0.0]), np.array([0.0, 1.0, 2.0, 0.5])
    got = similarity_bound(lb, tot, 0.0, 0.0)
    # 1 - LB / (Mq + Mc) with LB lowered by the slack 1e-6 + 3e-5 (Mq + Mc).
    want = np.array([1.0, 1 - (0.3 - 1e-6 - 3e-5) / 1.0, 1 - (2.0 - 1e-6 - 6e-5) / 2.0, 1.0])
    assert np.allclose(got, want, rtol=0, atol=1e-15)
    assert np.all(similarity_bound(lb, tot, 0.1, 0.1) >= 0.1)


def test_old_index_is_refused_with_a_rebuild_message(tmp_path, sample_index):
    old = tmp_path / "old.h5"
    old.write_bytes(Path(sample_index).read_bytes())
    with h5py.File(old, "r+") as f:
        f.attrs["tangleidx_format"] = np.int64(1)
    from tangleidx.index import open_index
    with pytest.raises(TangleIdxError) as err:
        open_index(old)
    assert str(err.value) == (f"{old}: index format 1 is older than this tangleidx (2): "
                              "rebuild it with tangleidx build")


def _capture(name, a, b):
    folder = SHARED / name
    if not folder.exists():
        pytest.skip(f"{folder} is absent (the real captures live in ../shared/data)")
    return tangleidx.describe(*_pair(folder / a, folder / b))


def _best_other(table, f):
    s = tangleidx.similarities(table.take([f]), table)[0]
    s[f] = -np.inf
    rows = np.arange(table.n_frames)
    return rows[np.lexsort((rows, -s))]


@pytest.mark.parametrize("name,a,b", [("cmu", "18_02.bvh", "19_02.bvh"), ("cmu-salsa", "60_02.bvh", "61_02.bvh")])
def test_real_captures_find_their_temporal_neighbours(name, a, b):
    t = _capture(name, a, b)
    frames = range(0, t.n_frames, 2)
    near = np.mean([abs(int(_best_other(t, f)[0]) - f) <= 3 for f in frames])
    # Issue 18: >= 90 % (measured 100 % and 96.2 %; the paper's measure: 5.3 % and 4.6 %).
    assert near >= 0.9


def test_salsa_turn_stays_tangled_and_its_frames_find_one_another():
    t = _capture("cmu-salsa", "60_02.bvh", "61_02.bvh")
    turn = np.arange(201, 215)
    assert np.all(np.diff(t.offsets)[turn] > 0)
    weighted = np.abs(t.gli) * t.weight
    mass = np.array([weighted[t.offsets[f]:t.offsets[f + 1]].sum() for f in turn])
    # The turn's two edge frames hold only weak elements (weighted mass 0.04 and 0.008
    # measured, against 0.4-15 inside): the graded measure counts them as nearly untangled,
    # and their best matches are the frames beside them. Every other frame of the turn finds
    # another frame of the turn first.
    for f, m in zip(turn, mass):
        best = int(_best_other(t, f)[0])
        if m < 0.1:
            assert f in (201, 214) and abs(best - f) == 1, (f, best, m)
        else:
            assert best in turn, (f, best)
