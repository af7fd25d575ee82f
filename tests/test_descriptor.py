"""describe() against an unfiltered computation over all 100 path pairs.

describe() skips every path pair whose bound (``descriptor.path_pair_bound``) stays within the
threshold, and untangles the rest in one compiled batch. The oracle here does neither: it
finds, by brute force over every block of every one of the 100 path pairs of every frame
(numpy, row range by row range), which path pairs hold a block whose |sum| exceeds the
threshold, reads each such matrix out of the segment GLI matrix with plain numpy indexing and
untangles it on its own (``tanglelist.untangle``, which finds its own minimal subtangles).
A bound that dropped a path pair it should keep, or a batch that mixed up frames or path
pairs, shows as a missing or misplaced element. The segment matrix is the same compiled one in
both (its agreement with the numpy closed form and with quadrature is test_gli.py's
business), so the two do the same arithmetic and must agree to the bit.

Frames: every frame of the committed samples, the real captures in ../shared/data/ (skipped
with a reason when absent) and random close-contact scenes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import scenes as S  # noqa: E402
import tangleidx  # noqa: E402
from tangleidx import body  # noqa: E402
from tangleidx.gli import segment_matrix  # noqa: E402
from tangleidx.subtangles import DEFAULT_THRESHOLD  # noqa: E402
from tangleidx.tanglelist import KIND_NAMES, TWIST_NAMES, TangleTable, untangle  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_bvh"
DATA = REPO.parent / "shared" / "data"
CAPTURES = {"cmu": ("18_02.bvh", "19_02.bvh"), "cmu-salsa": ("60_02.bvh", "61_02.bvh")}
KIND = {name: i for i, name in enumerate(KIND_NAMES)}
TWIST = {name: i for i, name in enumerate(TWIST_NAMES)}


def largest_block_sums(g: np.ndarray) -> np.ndarray:
    """(F, 10, 10): the largest |sum| of any block of each path pair's matrix, by brute force.

    For rows i0..i1 the sums of blocks (i0..i1, j0..j1) are differences of that row range's
    column prefix sums c[j1 + 1] - c[j0], so the largest |sum| over the row range is
    max(c) - min(c). Every row range of every path pair of every frame, in numpy; the padding
    past a path's length is zero, which changes no block's sum.
    """
    rows = g[:, body.PATH_SEGMENT[:, None, :, None], body.PATH_SEGMENT[None, :, None, :]]
    mats = rows * (body.PATH_SIGN[:, None, :, None] * body.PATH_SIGN[None, :, None, :])   # (F, 10, 10, L, L)
    size = mats.shape[-1]
    prefix = np.zeros(mats.shape[:3] + (size + 1, size + 1))
    prefix[..., 1:, 1:] = mats.cumsum(axis=3).cumsum(axis=4)
    out = np.zeros(mats.shape[:3])
    for i0 in range(size):
        c = prefix[..., i0 + 1:, :] - prefix[..., i0:i0 + 1, :]       # rows i0..i1 for every i1 > i0
        out = np.maximum(out, (c.max(axis=-1) - c.min(axis=-1)).max(axis=-1))
    return out


def unfiltered_describe(pos_a: np.ndarray, pos_b: np.ndarray, threshold: float = DEFAULT_THRESHOLD) -> TangleTable:
    """TangleTable of every frame: each of the 100 path pairs whose largest block sum exceeds
    the threshold (or comes within 1e-9 of it, where rounding could decide) untangled on its own."""
    pos_a, pos_b = np.asarray(pos_a, dtype=np.float64), np.asarray(pos_b, dtype=np.float64)
    g = segment_matrix(pos_a, pos_b)
    largest = np.concatenate([largest_block_sums(g[s:s + 64]) for s in range(0, len(g), 64)]
                             or [np.zeros((0, body.N_PATHS, body.N_PATHS))])
    frame, pair, kind, twist, gli = [], [], [], [], []
    for f, a, b in zip(*np.nonzero(largest > threshold - 1e-9)):      # frame, then path pair order
        seg_a, sign_a = body.PATH_SEGMENT[a, : body.PATH_LENGTH[a]], body.PATH_SIGN[a, : body.PATH_LENGTH[a]]
        seg_b, sign_b = body.PATH_SEGMENT[b, : body.PATH_LENGTH[b]], body.PATH_SIGN[b, : body.PATH_LENGTH[b]]
        matrix = g[f][np.ix_(seg_a, seg_b)] * np.outer(sign_a, sign_b)
        joints_a = pos_a[f, body.PATH_JOINT[a, : body.PATH_LENGTH[a] + 1]]
        joints_b = pos_b[f, body.PATH_JOINT[b, : body.PATH_LENGTH[b] + 1]]
        len_a = np.sqrt(((joints_a[1:] - joints_a[:-1]) ** 2).sum(axis=1))
        len_b = np.sqrt(((joints_b[1:] - joints_b[:-1]) ** 2).sum(axis=1))
        for k, v, t in untangle(matrix, threshold, len_a, len_b, joints_a, joints_b):
            frame.append(f); pair.append(a * body.N_PATHS + b)
            kind.append(KIND[k]); twist.append(TWIST[t]); gli.append(v)
    return TangleTable.from_elements(len(pos_a), np.array(frame, dtype=np.int64), np.array(pair),
                                     np.array(kind), np.array(twist), np.array(gli, dtype=np.float64))


def assert_same_tables(got: TangleTable, want: TangleTable, what: str) -> None:
    assert np.array_equal(got.offsets, want.offsets), f"{what}: element counts per frame differ"
    assert np.array_equal(got.path_pair, want.path_pair), what
    assert np.array_equal(got.kind, want.kind), what
    assert np.array_equal(got.twist, want.twist), what
    # The same matrix, prefix sums and untangling arithmetic: equal to the bit.
    assert np.array_equal(got.gli, want.gli), what


def sample_clips() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    from tangleidx.skeleton import load_character

    names = sorted(p.name[:-6] for p in SAMPLES.glob("*_A.bvh"))
    return {n: (load_character(SAMPLES / f"{n}_A.bvh").positions, load_character(SAMPLES / f"{n}_B.bvh").positions)
            for n in names}


@pytest.fixture(scope="module")
def samples() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return sample_clips()


def test_describe_equals_the_unfiltered_computation_on_the_samples(samples):
    near = 0
    for name, (a, b) in samples.items():
        want = unfiltered_describe(a, b)
        assert_same_tables(tangleidx.describe(a, b), want, name)
        if name in ("headlock", "piggyback"):
            # Also across batch boundaries (batches of 7 frames: elements shifted by the start).
            assert_same_tables(tangleidx.describe(a, b, batch_frames=7), want, f"{name}, batches of 7")
        bound = tangleidx.descriptor.path_pair_bound(segment_matrix(a, b))
        near += int(((bound > DEFAULT_THRESHOLD) & (bound <= DEFAULT_THRESHOLD + 0.03)).sum())
    # The comparison must see path pairs whose bound is only just above the threshold: a
    # filter that is a little too eager drops them (measured: 1,042 over the samples).
    assert near > 50


@pytest.mark.parametrize("capture", sorted(CAPTURES))
def test_describe_equals_the_unfiltered_computation_on_the_real_captures(capture):
    from tangleidx.skeleton import load_character

    folder = DATA / capture
    file_a, file_b = CAPTURES[capture]
    if not (folder / file_a).is_file() or not (folder / file_b).is_file():
        pytest.skip(f"the real capture {capture} is not at {folder}")
    a, b = load_character(folder / file_a).positions, load_character(folder / file_b).positions
    if capture == "cmu-salsa":
        # 526 frames: the tangled under-arm turns (frames ~100-260) whole, and every 4th
        # frame of the rest, to keep the test short.
        keep = np.r_[np.arange(0, 100, 4), np.arange(100, 260), np.arange(260, len(a), 4)]
        a, b = a[keep], b[keep]
    got = tangleidx.describe(a, b)
    assert_same_tables(got, unfiltered_describe(a, b), capture)
    if capture == "cmu-salsa":
        assert np.count_nonzero(np.diff(got.offsets)) >= 20     # measured 38 tangled frames


def test_describe_equals_the_unfiltered_computation_on_random_close_contact_scenes():
    rng = np.random.default_rng(22)
    families = [S.SCENE_FAMILIES[i % len(S.SCENE_FAMILIES)] for i in range(150)]
    a, b = S.frames(*[S.random_scene(rng, f) for f in families])
    got = tangleidx.describe(a, b)
    assert_same_tables(got, unfiltered_describe(a, b), "random scenes")
    assert got.n_elements > 500          # not vacuous: most scenes tangle (test_core_properties.py)


def test_describe_with_another_threshold_equals_the_unfiltered_computation(samples):
    """The bound is compared with the threshold given, not with 0.5."""
    a, b = samples["headlock"]
    for threshold in (0.3, 0.8):
        want = unfiltered_describe(a[::3], b[::3], threshold)
        assert_same_tables(tangleidx.describe(a[::3], b[::3], threshold), want, f"threshold {threshold}")
        assert want.n_elements > 0
