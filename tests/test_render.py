"""Tests of tangleidx.render and the `render` / `timeline` commands and `query --render`.

The geometry of the auto view is checked on hand-made segments with known answers; the
pictures are drawn from the sample clips and read back (size, not blank, where the tangle
colour is); the headlock test checks what the renderer drew (its segment list and the
matplotlib artists) against tangleidx.descriptor.tangled_segments.
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import matplotlib.image as mpimg  # noqa: E402
from hypothesis import given, settings, strategies as st  # noqa: E402
from matplotlib.colors import to_hex, to_rgb  # noqa: E402

from tangleidx import body, render  # noqa: E402
from tangleidx.descriptor import describe, tangled_segments  # noqa: E402
from tangleidx.gli import segment_gli  # noqa: E402
from tangleidx.errors import InputError  # noqa: E402
from tangleidx.index import open_index  # noqa: E402
from tangleidx.skeleton import load_character  # noqa: E402
from tangleidx.tanglelist import TangleTable  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RIGHT_ARM = {"r_clavicle", "r_upper_arm", "r_forearm", "r_hand"}
NECK_HEAD = {"lower_neck", "neck", "head"}
# A pixel "is" a colour when each RGB channel is within this of it: antialiasing blends the
# edges of lines with the white background, and the cores of thick lines keep the exact colour.
COLOUR_TOL = 0.06


from clitools import one_line_error, run  # noqa: E402










@pytest.fixture(scope="module")
def index(sample_index):
    idx = open_index(sample_index)
    yield idx
    idx.close()


def frame(samples_dir, clip, f):
    a = load_character(samples_dir / f"{clip}_A.bvh").positions[f]
    b = load_character(samples_dir / f"{clip}_B.bvh").positions[f]
    return a, b


def axes3d(size=(400, 400)):
    fig = render._figure(size)
    return fig, render._add_3d(fig, [0, 0, 1, 1])


def colour_pixels(img: np.ndarray, colour: str) -> int:
    rgb = np.asarray(to_rgb(colour))
    return int((np.abs(img[..., :3] - rgb) < COLOUR_TOL).all(axis=-1).sum())


def read_png(path: Path) -> np.ndarray:
    assert path.read_bytes()[:8] == render.MAGIC["png"]
    return mpimg.imread(path)


def assert_not_blank(img: np.ndarray, min_ink: int) -> None:
    rgb = img[..., :3]
    # the background is white; anything darker than 0.9 in some channel is ink
    ink = int((rgb < 0.9).any(axis=-1).sum())
    assert ink > min_ink, ink
    assert float(rgb.var()) > 1e-3     # a blank or single-colour picture has variance ~0


# ----------------------------------------------------------------------------- small helpers

def test_output_format_by_extension():
    assert render.output_format("a.png") == "png"
    assert render.output_format("a.SVG") == "svg"
    assert render.output_format("dir/a.pdf") == "pdf"
    assert render.output_format("picture") == "png"
    with pytest.raises(InputError, match=r"^x\.jpg: unsupported picture format '\.jpg'"):
        render.output_format("x.jpg")


def test_parse_size():
    assert render.parse_size("800x600") == (800, 600)
    assert render.parse_size(" 64X10000 ") == (64, 10000)
    for bad in ("800", "800x", "10x10", "axb", "800x600x3", "-800x600"):
        with pytest.raises(InputError):
            render.parse_size(bad)


def test_safe_name():
    assert render.safe_name("headlock:40") == "headlock_40"
    assert render.safe_name("hug@1.5") == "hug@1.5"
    assert render.safe_name("../a/A.bvh,b/B.bvh:3") == "_a_A.bvh_b_B.bvh_3"
    assert render.safe_name("x" * 300) == "x" * 120


# ------------------------------------------------------------------------------- geometry

def seg(p0, p1):
    return np.array([[p0, p1]], dtype=float)


def test_view_overlap_parallel_segments():
    a = seg((0, 0, 0), (1, 0, 0))
    b = seg((0, 0, 0.5), (1, 0, 0.5))      # 0.5 above a
    dirs = np.array([[0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0]])
    ov = render.view_overlap(a, b, dirs, radius=0.05)
    # from above the two project onto the same line: every sample overlaps; from the side
    # and from the end they stay 0.5 apart, far more than the radius
    np.testing.assert_array_equal(ov, [1.0, 0.0, 0.0])


def test_view_overlap_crossing_segments_counts_samples_near_the_crossing():
    a = seg((0, 0, 0), (1, 0, 0))
    b = seg((0.5, -0.5, 0), (0.5, 0.5, 0))  # crosses a at its middle
    ov = render.view_overlap(a, b, np.array([[0, 0, 1.0]]), radius=0.1, samples=12)
    # samples at k/11: within 0.1 of the crossing are k = 5, 6 on each: 4 of 24
    assert ov[0] == pytest.approx(4 / 24, abs=1e-12)   # exact count; float division only
    # weights: b twice as heavy -> (2 + 2*2) / (12 + 2*12)
    ov_w = render.view_overlap(a, b, np.array([[0, 0, 1.0]]), radius=0.1, weights_a=[1.0], weights_b=[2.0],
                               samples=12)
    assert ov_w[0] == pytest.approx(6 / 36, abs=1e-12)


def test_view_overlap_rejects_bad_weights():
    with pytest.raises(InputError):
        render.view_overlap(seg((0, 0, 0), (1, 0, 0)), seg((0, 1, 0), (1, 1, 0)), np.array([[0, 0, 1.0]]),
                            radius=0.1, weights_a=[-1.0])


def test_up_rotation_is_proper_and_finds_up(samples_dir):
    a, b = frame(samples_dir, "apart", 10)          # Y-up files
    rot = render.up_rotation(a, b)
    np.testing.assert_array_equal(rot, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    # the same scene stored Z-up (x, -z, y) is already in plot coordinates
    za, zb = a @ rot.T, b @ rot.T
    np.testing.assert_array_equal(render.up_rotation(za, zb), np.eye(3))
    for r in (rot, render.up_rotation(-a, -b)):     # upside down: up is -Y
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)   # a rotation, no mirror


def test_drawing_does_not_depend_on_the_files_up_axis(samples_dir):
    a, b = frame(samples_dir, "headlock", 40)
    t = tangled_segments(a, b)
    rot = render.up_rotation(a, b)
    _, ax1 = axes3d()
    _, ax2 = axes3d()
    d1 = render.draw_pair(ax1, a, b, t, view="auto")
    d2 = render.draw_pair(ax2, a @ rot.T, b @ rot.T, t, view="auto")    # the scene stored Z-up
    assert [(d.color, d.width) for d in d1] == [(d.color, d.width) for d in d2]
    np.testing.assert_allclose([d.start for d in d1], [d.start for d in d2], atol=1e-9)  # float rounding
    assert (ax1.tangleidx_view.elev, ax1.tangleidx_view.azim) == (ax2.tangleidx_view.elev, ax2.tangleidx_view.azim)


def rest_pose(shift):
    """A crude standing figure (22, 3), Y up, about 1.7 high, at ``shift``."""
    p = {
        "pelvis": (0, 1.0, 0), "spine": (0, 1.15, 0), "chest": (0, 1.35, 0), "neck": (0, 1.5, 0),
        "head": (0, 1.58, 0), "head_end": (0, 1.75, 0),
        "l_shoulder": (0.18, 1.45, 0), "l_elbow": (0.45, 1.45, 0), "l_wrist": (0.7, 1.45, 0), "l_hand_end": (0.8, 1.45, 0),
        "r_shoulder": (-0.18, 1.45, 0), "r_elbow": (-0.45, 1.45, 0), "r_wrist": (-0.7, 1.45, 0), "r_hand_end": (-0.8, 1.45, 0),
        "l_hip": (0.1, 0.95, 0), "l_knee": (0.1, 0.5, 0), "l_ankle": (0.1, 0.08, 0), "l_foot_end": (0.1, 0.0, 0.15),
        "r_hip": (-0.1, 0.95, 0), "r_knee": (-0.1, 0.5, 0), "r_ankle": (-0.1, 0.08, 0), "r_foot_end": (-0.1, 0.0, 0.15),
    }
    return np.array([p[j] for j in body.JOINTS], dtype=float) + np.asarray(shift, dtype=float)


@settings(max_examples=25, deadline=None)
@given(st.floats(-180, 180), st.floats(0.3, 3.0), st.integers(0, 2**32 - 1))
def test_auto_view_overlaps_no_more_than_the_named_views(angle, distance, seed):
    rng = np.random.default_rng(seed)
    a = rest_pose((0, 0, 0)) + rng.normal(0, 0.05, (22, 3))
    turn = np.radians(angle)
    b = rest_pose((distance * np.cos(turn), 0, distance * np.sin(turn))) + rng.normal(0, 0.05, (22, 3))
    tangles = [(0, np.array([10, 11, 12]), np.array([2, 3, 4]), 1.0)]    # A's right arm, B's neck
    auto = render.choose_view(a, b, tangles, "auto")
    front = render.choose_view(a, b, tangles, "front")

    def cost(v):     # what auto minimises: bone overlap plus the penalty for heads in one place
        return v.overlap + render.AUTO_HEAD_WEIGHT * v.heads

    assert cost(auto) <= cost(front) + 1e-12                     # front is a candidate, at no tie penalty
    for name in ("side",):
        other = render.choose_view(a, b, tangles, name)
        angle_from_front = math.acos(np.clip(render.camera_direction(other.elev, other.azim)
                                             @ render.camera_direction(front.elev, front.azim), -1, 1))
        # a candidate too, but its tie-break penalty may let a slightly worse one nearer the front win
        assert cost(auto) <= cost(other) + render.AUTO_TIE_WEIGHT * angle_from_front + 1e-12


def test_named_views_of_a_pair_side_by_side():
    a, b = rest_pose((0, 0, 0)), rest_pose((2.0, 0, 0))   # B 2 to A's left (+X), both face +Z
    rot = render.up_rotation(a, b)
    views = {v: render.choose_view(a, b, None, v) for v in ("front", "side", "top")}
    # front looks along A's facing direction: file +Z is plot -Y, so the camera sits at azimuth 270
    assert (views["front"].elev, views["front"].azim) == (render.VIEW_ELEVATION, pytest.approx(270.0))
    assert views["side"].azim == pytest.approx(0.0, abs=1e-9)          # 90 degrees on, along the pelvis line
    assert views["top"].elev == 90.0
    assert views["front"].overlap == 0.0                             # side by side: nothing overlaps
    assert rot.shape == (3, 3)


# --------------------------------------------------------------------------- what is drawn

def shares_by_hand(a, b, tangles):
    """Each bone's share of the |GLI| inside the twist regions, from the numpy statement of the
    segment GLI (tangleidx.gli.segment_gli), pair by pair: the oracle for render.bone_shares."""
    pairs = {(i, j) for _, sa, sb, _ in tangles for i in sa for j in sb}
    wa, wb = np.zeros(body.N_SEGMENTS), np.zeros(body.N_SEGMENTS)
    for i, j in pairs:
        g = abs(float(segment_gli(a[body.SEGMENT_START[i]], a[body.SEGMENT_END[i]],
                                  b[body.SEGMENT_START[j]], b[body.SEGMENT_END[j]])))
        wa[i] += g
        wb[j] += g
    return wa / wa.sum(), wb / wb.sum()


def test_bone_shares_match_the_segment_gli(samples_dir):
    for clip, f in (("headlock", 40), ("hug", 60)):
        a, b = frame(samples_dir, clip, f)
        t = tangled_segments(a, b)
        sa, sb = render.bone_shares(a, b, t)
        ea, eb = shares_by_hand(a, b, t)
        # the compiled kernel and the numpy formula agree to float rounding (~1e-12 relative)
        np.testing.assert_allclose(sa, ea, atol=1e-9)
        np.testing.assert_allclose(sb, eb, atol=1e-9)
        assert sa.sum() == pytest.approx(1.0) and sb.sum() == pytest.approx(1.0)
    z = render.bone_shares(a, b, [])
    assert not z[0].any() and not z[1].any()


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=21, max_size=21), st.floats(0.1, 1.0))
def test_bone_grades_mark_the_fewest_bones_that_reach_the_share(raw, mark):
    share = np.asarray(raw)
    grades = render.bone_grades(share, mark)
    if share.sum() == 0:
        assert not grades.any()
        return
    share = share / share.sum()
    marked = grades > 0
    assert share[marked].sum() >= mark - 1e-9                    # they carry the share ...
    if marked.any():
        lightest = share[marked].min()
        # ... and no smaller set does: dropping the lightest marked bone falls short
        assert share[marked].sum() - lightest < mark + 1e-9 or lightest == 0
        assert (share[~marked] <= lightest + 1e-15).all()          # the heaviest are the marked
    for g, (least, *_rest) in enumerate(render.GRADES):        # grade by own share
        level = len(render.GRADES) - g
        assert (share[grades == level] >= least).all()


def test_headlock_frame_marks_the_bones_that_carry_the_tangle(samples_dir):
    a, b = frame(samples_dir, "headlock", 40)
    tangles = tangled_segments(a, b)
    assert tangles, "headlock frame 40 must be tangled"
    fig, ax = axes3d()
    drawn = render.draw_pair(ax, a, b, tangles, view="front")
    assert len(drawn) == 2 * body.N_SEGMENTS
    shares = shares_by_hand(a, b, tangles)
    for k, (char, base) in enumerate((("A", render.COLOR_A), ("B", render.COLOR_B))):
        mine = [d for d in drawn if d.character == char]
        np.testing.assert_allclose([d.share for d in mine], shares[k], atol=1e-9)
        expect = render.bone_grades(shares[k])
        assert [d.grade for d in mine] == list(expect)
        assert all(d.tangled == (d.color == render.COLOR_TANGLE) == (d.grade > 0) for d in mine)
        assert all(d.color == base and d.width == render.WIDTH_PLAIN for d in mine if not d.tangled)
        marked = [d for d in mine if d.tangled]
        assert sum(d.share for d in marked) >= render.MARK_SHARE
        # heavier grades are drawn wider and more opaque
        for d in marked:
            assert (d.width, d.alpha) == render.GRADES[len(render.GRADES) - d.grade][1:3]
    names_a = {d.name for d in drawn if d.character == "A" and d.tangled}
    names_b = {d.name for d in drawn if d.character == "B" and d.tangled}
    assert {"r_upper_arm", "r_forearm", "r_hand"} <= names_a <= RIGHT_ARM | {"thorax", "r_thigh"}
    assert {"neck", "head", "lower_neck"} <= names_b
    top_a = {d.name for d in drawn if d.character == "A" and d.grade == len(render.GRADES)}
    assert top_a and top_a <= RIGHT_ARM                          # the arm round the neck ...
    top_b = {d.name for d in drawn if d.character == "B" and d.grade == len(render.GRADES)}
    assert "neck" in top_b                                       # ... and the neck it goes round
    # the artists on the axes are exactly these: colour, width, end points
    artists = ax.tangleidx_artists
    assert [x[0] for x in artists] == drawn
    for d, line, core in artists:
        assert to_hex(line.get_color()) == d.color.lower()
        assert line.get_linewidth() == pytest.approx(d.width)
        xs, ys, zs = line.get_data_3d()
        np.testing.assert_allclose(np.array([xs, ys, zs]).T, [d.start, d.end], atol=1e-12)
        assert (core is not None) == d.tangled
        if core is not None:
            assert to_hex(core.get_color()) == (render.COLOR_A if d.character == "A" else render.COLOR_B).lower()
    assert len(ax.lines) == 2 * body.N_SEGMENTS + sum(d.tangled for d in drawn)


def test_a_hug_marks_the_arms_and_trunks_not_the_legs(samples_dir):
    # the issue: in a hug every one of the 42 bones was highlighted
    a, b = frame(samples_dir, "hug", 60)
    _, ax = axes3d()
    drawn = render.draw_pair(ax, a, b, tangled_segments(a, b), view="front")
    marked = {(d.character, d.name) for d in drawn if d.tangled}
    assert 6 <= len(marked) <= 24
    legs = {"l_shin", "r_shin", "l_foot", "r_foot"}
    assert not {n for _, n in marked} & legs
    assert {n for c, n in marked if c == "A"} & {"l_forearm", "r_forearm"}


def test_swapped_headlock_marks_the_other_roles(samples_dir):
    a, b = frame(samples_dir, "headlock_swapped", 40)
    _, ax = axes3d()
    drawn = render.draw_pair(ax, a, b, tangled_segments(a, b), view="front")
    top = len(render.GRADES)
    top_a = {d.name for d in drawn if d.character == "A" and d.grade == top}
    top_b = {d.name for d in drawn if d.character == "B" and d.grade == top}
    assert top_a & NECK_HEAD                  # B holds A's neck here
    assert top_b and top_b <= RIGHT_ARM


def test_apart_frame_has_no_tangle_coloured_segment(samples_dir):
    a, b = frame(samples_dir, "apart", 30)
    tangles = tangled_segments(a, b)
    assert tangles == []
    _, ax = axes3d()
    drawn = render.draw_pair(ax, a, b, tangles, view="auto")
    assert not any(d.tangled or d.color == render.COLOR_TANGLE for d in drawn)
    assert {d.color for d in drawn if d.character == "A"} == {render.COLOR_A}
    assert {d.color for d in drawn if d.character == "B"} == {render.COLOR_B}
    assert {d.width for d in drawn} == {render.WIDTH_PLAIN}
    assert len(ax.lines) == 2 * body.N_SEGMENTS
    assert ax.tangleidx_view.overlap == 0.0      # 2 m apart: some view shows them apart


def test_draw_pair_validates_input(samples_dir):
    a, b = frame(samples_dir, "apart", 0)
    _, ax = axes3d()
    with pytest.raises(InputError, match="position_a must have shape"):
        render.draw_pair(ax, a[:20], b)
    bad = b.copy(); bad[3, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        render.draw_pair(ax, a, bad)
    with pytest.raises(InputError, match="view 'diagonal'"):
        render.draw_pair(ax, a, b, view="diagonal")
    with pytest.raises(InputError, match="segment indices"):
        render.draw_pair(ax, a, b, [(0, np.array([25]), np.array([1]), 1.0)])


# ------------------------------------------------------------------------------- captions

def test_caption_truncates_heaviest_first():
    # 15 path pairs on one frame; path pair p has 6 elements of GLI (p + 1) / 10 each
    pp = np.repeat(np.arange(15), 6)
    gli = (pp + 1) / 10.0
    table = TangleTable.from_elements(1, np.zeros(len(pp), np.int64), pp, np.zeros_like(pp),
                                      np.zeros_like(pp), gli)
    lines = render.caption_lines(table, 0, max_lines=12, max_items=4)
    assert len(lines) == 1 + 12 + 1
    assert lines[0].startswith("15 tangled path pairs, |GLI| mass 72.00")   # 6 * (0.1 + ... + 1.5)
    assert lines[1].startswith(f"A:{body.PATH_NAMES[1]}")                    # pair 14 = path 1 x path 4
    assert lines[1].rstrip().endswith("AB +1.50 H, +2 more")
    assert lines[1].count("AB +1.50 H") == 4
    assert lines[-1] == "... and 3 more path pairs"
    assert render.caption_lines(TangleTable.empty(1), 0) == ["no tangles"]


def test_caption_matches_the_frame(samples_dir):
    a, b = frame(samples_dir, "headlock", 40)
    table = describe(a[None], b[None])
    lines = render.caption_lines(table, 0, max_lines=200, max_items=50)
    n_pairs = len(np.unique(table.path_pair))
    assert len(lines) == 1 + n_pairs
    assert sum(line.count(" H") + line.count(" V") + line.count(" N") for line in lines[1:]) == table.n_elements


# ------------------------------------------------------------------------------ pictures

def test_posture_png_default_size_not_blank_and_marked(samples_dir, tmp_path):
    a, b = frame(samples_dir, "headlock", 40)
    table = describe(a[None], b[None])
    fig, _ = render.posture_figure(a, b, table, tangled_segments(a, b), title="headlock 40")
    img = read_png(render.save_figure(fig, tmp_path / "h.png"))
    assert img.shape == (1000, 1000, 4)
    assert_not_blank(img, 20000)
    # the 12 marked bones at 3.5-9 pt over ~100-200 px each, less what overlaps: > 1500
    assert colour_pixels(img, render.COLOR_TANGLE) > 1500
    assert colour_pixels(img, render.COLOR_A) > 100     # untangled bones and the cores of tangled ones
    assert colour_pixels(img, render.COLOR_B) > 100


def test_apart_png_has_no_tangle_colour(samples_dir, tmp_path):
    a, b = frame(samples_dir, "apart", 30)
    fig, _ = render.posture_figure(a, b, describe(a[None], b[None]), [], size=(500, 400))
    img = read_png(render.save_figure(fig, tmp_path / "apart.png"))
    assert img.shape == (400, 500, 4)
    assert_not_blank(img, 2000)
    assert colour_pixels(img, render.COLOR_TANGLE) == 0
    assert colour_pixels(img, render.COLOR_A) > 200 and colour_pixels(img, render.COLOR_B) > 200


def test_svg_and_pdf_outputs(samples_dir, tmp_path):
    a, b = frame(samples_dir, "hug", 60)
    t = tangled_segments(a, b)
    for ext in ("svg", "pdf"):
        fig, _ = render.posture_figure(a, b, describe(a[None], b[None]), t, size=(400, 400))
        path = render.save_figure(fig, tmp_path / f"hug.{ext}")
        data = path.read_bytes()
        assert data.startswith(render.MAGIC[ext])
        assert len(data) > 5000
    assert b"<svg" in (tmp_path / "hug.svg").read_bytes()[:2000]
    assert (tmp_path / "hug.pdf").read_bytes().rstrip().endswith(b"%%EOF")


def test_save_figure_refuses_bad_extension_and_missing_folder(tmp_path):
    fig = render._figure((100, 100))
    with pytest.raises(InputError, match="unsupported picture format '.gif'"):
        render.save_figure(fig, tmp_path / "x.gif")
    with pytest.raises(InputError, match="folder .* does not exist"):
        render.save_figure(fig, tmp_path / "nope" / "x.png")


def test_timeline_rows_colours_and_threshold(tmp_path):
    t = np.arange(30) / 30.0
    mass = np.zeros((30, 100))
    mass[5:20, 7] = 0.8
    mass[10:12, 42] = 0.2
    mass[25:, 99] = np.linspace(0.1, 1.5, 5)
    fig, rows = render.timeline_figure(mass, t, threshold=0.5, title="synthetic")
    np.testing.assert_array_equal(rows, [7, 42, 99])
    labels = [x.get_text() for x in fig.axes[0].get_yticklabels()]
    assert labels == [f"A:{body.PATH_NAMES[p // 10]} x B:{body.PATH_NAMES[p % 10]}" for p in (7, 42, 99)]
    img = read_png(render.save_figure(fig, tmp_path / "t.png"))
    assert img.shape == (max(360, 22 * 3 + 150), 1200, 4)
    assert_not_blank(img, 5000)
    cmap, norm = render.timeline_colormap(0.5, 1.5)
    below, above = np.array(cmap(norm(0.5 - 1e-6))[:3]), np.array(cmap(norm(0.5 + 1e-6))[:3])
    near_below = np.array(cmap(norm(0.5 - 0.02))[:3])
    # a jump at the threshold (grey -> yellow) far larger than a step of 0.02 below it
    assert np.abs(below - above).max() > 0.3
    assert np.abs(below - near_below).max() < 0.05
    assert below.max() - below.min() < 0.1      # grey below the threshold: channels nearly equal


def test_timeline_validates_input():
    with pytest.raises(InputError, match="mass must have shape"):
        render.timeline_figure(np.zeros((3, 10)), np.arange(3.0))
    with pytest.raises(InputError, match="times must increase"):
        render.timeline_figure(np.zeros((3, 100)), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(InputError, match="3 entries for 2 frames"):
        render.timeline_figure(np.zeros((2, 100)), np.arange(3.0))


def test_contact_sheet_grid(samples_dir, tmp_path):
    a, b = frame(samples_dir, "headlock", 40)
    t = tangled_segments(a, b)
    panels = [render.Panel(a, b, f"panel {i}", t) for i in range(5)]
    fig, drawn = render.contact_sheet(panels, title="five", panel_size=(300, 320))
    assert len(drawn) == 5 and all(len(d) == 42 for d in drawn)
    img = read_png(render.save_figure(fig, tmp_path / "sheet.png"))
    assert img.shape == (2 * 320 + 40, 3 * 300, 4)     # 5 panels: 2 rows of 3
    assert_not_blank(img, 10000)


# ---------------------------------------------------------------------------------- CLI

def test_cli_render_png_default_size(sample_index, tmp_path):
    out = tmp_path / "h.png"
    result = run(["render", sample_index, "headlock:40", "-o", out])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    assert f"wrote {out}" in result.stderr
    img = read_png(out)
    assert img.shape == (1000, 1000, 4)
    assert colour_pixels(img, render.COLOR_TANGLE) > 1500      # as in the posture test above


def test_cli_render_views_sizes_and_formats(sample_index, tmp_path):
    for view, ext in (("front", "svg"), ("top", "pdf"), ("side", "png")):
        out = tmp_path / f"p.{ext}"
        result = run(["render", sample_index, "piggyback@1.0", "-o", out, "--view", view, "--size", "320x240"])
        assert result.exit_code == 0, result.stderr
        assert out.read_bytes().startswith(render.MAGIC[ext])
    assert mpimg.imread(tmp_path / "p.png").shape == (240, 320, 4)


def test_cli_render_file_pair_ref(sample_index, samples_dir, tmp_path):
    out = tmp_path / "pair.png"
    ref = f"{samples_dir / 'headlock_A.bvh'},{samples_dir / 'headlock_B.bvh'}:40"
    result = run(["render", sample_index, ref, "-o", out, "--size", "400x400"])
    assert result.exit_code == 0, result.stderr
    a, b = frame(samples_dir, "headlock", 40)
    sa, sb = render.bone_shares(a, b, tangled_segments(a, b))
    n = int((render.bone_grades(sa) > 0).sum() + (render.bone_grades(sb) > 0).sum())
    assert 0 < n < 42
    assert f"({n} of 42 bones marked: those that carry 70% of the tangle's |GLI|)" in result.stderr
    assert read_png(out).shape == (400, 400, 4)


def test_cli_render_errors_are_one_line(sample_index, tmp_path):
    cases = [
        (["render", sample_index, "nosuchclip:3", "-o", tmp_path / "x.png"], "no clip 'nosuchclip'"),
        (["render", sample_index, "headlock:9999", "-o", tmp_path / "x.png"], "out of range"),
        (["render", sample_index, "headlock", "-o", tmp_path / "x.png"], "expected CLIP:FRAME"),
        (["render", sample_index, "headlock:40", "-o", tmp_path / "missing" / "x.png"], "does not exist"),
        (["render", sample_index, "headlock:40", "-o", tmp_path / "x.bmp"], "unsupported picture format '.bmp'"),
        (["render", tmp_path / "no.h5", "headlock:40", "-o", tmp_path / "x.png"], "no such index file"),
        (["timeline", sample_index, "nosuchclip", "-o", tmp_path / "x.png"], "no clip named 'nosuchclip'"),
        (["timeline", sample_index, "hug", "-o", tmp_path / "missing" / "t.png"], "does not exist"),
        (["timeline", sample_index, "hug", "-o", tmp_path / "t.tiff"], "unsupported picture format"),
    ]
    for args, text in cases:
        result = run(args)
        assert result.exit_code == 2, (args, result.stderr)
        assert text in one_line_error(result), (args, result.stderr)
    assert not list(tmp_path.iterdir())


def test_cli_render_bad_size_is_a_usage_error(sample_index, tmp_path):
    result = run(["render", sample_index, "headlock:40", "-o", tmp_path / "x.png", "--size", "big"])
    assert result.exit_code == 2
    assert "WIDTHxHEIGHT" in result.stderr


def test_cli_without_matplotlib(sample_index, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)     # `import matplotlib` now fails
    for args in (["render", sample_index, "headlock:40", "-o", tmp_path / "x.png"],
                 ["timeline", sample_index, "headlock", "-o", tmp_path / "t.png"],
                 ["query", sample_index, "headlock:40", "-k", "2", "--render", tmp_path / "q"]):
        result = run(args)
        assert result.exit_code == 2
        line = one_line_error(result)
        assert line.endswith("pip install 'tangleidx[viz]'")
        assert result.stdout == ""
    assert not list(tmp_path.iterdir())


def test_cli_timeline(sample_index, index, tmp_path):
    out = tmp_path / "t.png"
    result = run(["timeline", sample_index, "headlock", "-o", out])
    assert result.exit_code == 0, result.stderr
    c = index.clip("headlock")
    n_rows = int((index.mass_columns[:, c.first_row:c.first_row + c.n_indexed] > 0).any(axis=1).sum())
    assert n_rows > 0
    assert f"({n_rows} path pairs tangled in some frame)" in result.stderr
    img = read_png(out)
    assert img.shape == (max(360, 22 * n_rows + 150), 1200, 4)
    assert_not_blank(img, 20000)
    # above-threshold cells are yellow to red: plenty of strongly red-dominant pixels
    rgb = img[..., :3]
    assert int(((rgb[..., 0] - rgb[..., 2]) > 0.4).sum()) > 10000


def test_cli_timeline_untangled_clip_and_vector_formats(sample_index, tmp_path):
    result = run(["timeline", sample_index, "apart", "-o", tmp_path / "a.png", "--size", "600x300"])
    assert result.exit_code == 0, result.stderr
    assert "(0 path pairs tangled in some frame)" in result.stderr
    assert read_png(tmp_path / "a.png").shape == (300, 600, 4)
    for ext in ("svg", "pdf"):
        out = tmp_path / f"t.{ext}"
        assert run(["timeline", sample_index, "hug", "-o", out]).exit_code == 0
        assert out.read_bytes().startswith(render.MAGIC[ext])
    first = (tmp_path / "t.svg").read_bytes()
    assert run(["timeline", sample_index, "hug", "-o", tmp_path / "t.svg"]).exit_code == 0
    assert (tmp_path / "t.svg").read_bytes() == first          # no date, fixed ids: same bytes


def test_cli_query_render(sample_index, tmp_path):
    folder = tmp_path / "pics"                                  # created by --render
    result = run(["query", sample_index, "headlock:40", "-k", "3", "--exclude-clip", "--format", "json",
                  "--render", folder])
    assert result.exit_code == 0, result.stderr
    assert len(result.stdout.splitlines()) == 3                 # stdout stays the results only
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["query-headlock_40-01.png", "query-headlock_40-02.png", "query-headlock_40-03.png",
                     "query-headlock_40.png"]
    sheet = read_png(folder / "query-headlock_40.png")
    assert sheet.shape == (render.PANEL_SIZE[1] + 40, 4 * render.PANEL_SIZE[0], 4)   # 4 panels in a row
    assert_not_blank(sheet, 20000)
    assert colour_pixels(sheet, render.COLOR_TANGLE) > 2000
    for p in names[:3]:
        img = read_png(folder / p)
        assert img.shape == (1000, 1000, 4)
        assert_not_blank(img, 20000)


def test_cli_query_render_batch_and_bad_folder(sample_index, tmp_path):
    folder = tmp_path / "batch"
    result = run(["query", sample_index, "-", "-k", "1", "--render", folder], input="hug:60\napart@1.0\n")
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["query-apart@1.0-01.png", "query-apart@1.0.png",
                                                        "query-hug_60-01.png", "query-hug_60.png"]
    result = run(["query", sample_index, "hug:60", "--render", tmp_path / "no" / "such"])
    assert result.exit_code == 2
    assert "does not exist" in one_line_error(result)
    assert result.stdout == ""                                  # refused before any search


@pytest.fixture()
def one_clip_index(samples_dir, tmp_path):
    """An index of a copy of the headlock clip, so the copy can be moved or changed."""
    folder = tmp_path / "capture"
    folder.mkdir()
    for side in "AB":
        shutil.copy(samples_dir / f"headlock_{side}.bvh", folder / f"headlock_{side}.bvh")
    path = tmp_path / "one.h5"
    assert run(["build", folder, "-o", path, "-q"]).exit_code == 0
    return path, folder


def test_cli_render_when_source_files_moved_or_changed(one_clip_index, tmp_path):
    path, folder = one_clip_index
    (folder / "headlock_B.bvh").rename(tmp_path / "elsewhere.bvh")
    result = run(["render", path, "headlock:40", "-o", tmp_path / "x.png"])
    assert result.exit_code == 2
    line = one_line_error(result)
    assert str(folder / "headlock_B.bvh") in line and "file not found" in line
    text = (tmp_path / "elsewhere.bvh").read_text()
    (folder / "headlock_B.bvh").write_text(text + "\n")          # one byte more: another sha256
    result = run(["render", path, "headlock:40", "-o", tmp_path / "x.png"])
    assert result.exit_code == 2
    assert "contents changed since the index was built" in one_line_error(result)
    assert not (tmp_path / "x.png").exists()


# ------------------------------------------------------------- shared view, heads, labels

def turned(pos, degrees, shift):
    """pos (22, 3), Y up, turned about +Y by ``degrees`` and shifted by ``shift`` (x, z)."""
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return pos @ rot.T + np.array([shift[0], 0.0, shift[1]])


def test_aligned_pairs_put_a_turned_copy_back_onto_the_original(samples_dir):
    a, b = frame(samples_dir, "headlock", 40)
    ta, tb = turned(a, 70.0, (3.0, -2.0)), turned(b, 70.0, (3.0, -2.0))
    rot = render.up_rotation(a, b)
    za, zb = ta @ rot.T, tb @ rot.T                  # the copy stored Z-up, as some exports are
    (qa, qb), (ra, rb), (sa, sb) = render.aligned_pairs([(a, b), (ta, tb), (za, zb)])
    np.testing.assert_allclose(qa, a @ rot.T, atol=1e-12)        # the first is only brought upright
    # a rigid copy lands exactly on it (float rounding of a turn and a shift: ~1e-12 of ~100)
    for x, y in ((ra, qa), (rb, qb), (sa, qa), (sb, qb)):
        np.testing.assert_allclose(x, y, atol=1e-9)


def test_aligned_pairs_bring_another_length_unit_to_the_first(samples_dir):
    a, b = frame(samples_dir, "headlock", 40)
    cm = (turned(a, 30.0, (1.0, 2.0)) * 100.0, turned(b, 30.0, (1.0, 2.0)) * 100.0)   # metres -> cm
    (qa, qb), (ra, rb) = render.aligned_pairs([(a, b), cm])
    np.testing.assert_allclose(ra, qa, atol=1e-9)
    np.testing.assert_allclose(rb, qb, atol=1e-9)
    # a person 1.5 times as tall is another person, not another unit: kept at its size
    big = np.concatenate([a, b]) * 1.5
    assert render.unit_scale(np.concatenate([a, b]), big) == 1.0
    assert render.unit_scale(np.concatenate([a, b]), big * 100) == pytest.approx(1 / 150)


def test_aligned_pairs_is_the_least_squares_fit(samples_dir):
    from tangleidx.placement import ALIGN_INDEX
    q = frame(samples_dir, "headlock", 40)
    r = frame(samples_dir, "headlock_b", 70)
    (qa, qb), (ra, rb) = render.aligned_pairs([q, r])
    target = np.concatenate([qa, qb])[ALIGN_INDEX]
    moved = np.concatenate([ra, rb])[ALIGN_INDEX]

    def cost(m):           # horizontal (plot x, y) squared distance of the root joints
        return float(((m[:, :2] - target[:, :2]) ** 2).sum())

    best = cost(moved)
    centre = moved[:, :2].mean(0)
    for angle in (-5.0, 5.0):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        m = moved.copy()
        m[:, :2] = (moved[:, :2] - centre) @ np.array([[c, -s], [s, c]]).T + centre
        assert cost(m) > best
    for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)):
        m = moved.copy()
        m[:, :2] += 0.5 * np.array([dx, dy])
        assert cost(m) > best
    # heights are kept
    np.testing.assert_allclose(np.sort(np.concatenate([ra, rb])[:, 2]),
                               np.sort((np.concatenate(r) @ render.up_rotation(*r).T)[:, 2]), atol=1e-9)


def test_contact_sheet_shares_one_camera_and_box(samples_dir, tmp_path):
    refs = [("headlock", 40), ("headlock_b", 70), ("hug", 60), ("apart", 30)]
    panels = []
    for clip, f in refs:
        a, b = frame(samples_dir, clip, f)
        panels.append(render.Panel(a, b, f"{clip}:{f}", tangled_segments(a, b)))
    fig, drawn = render.contact_sheet(panels, title="shared", panel_size=(300, 340))
    axes = fig.tangleidx_axes
    assert len(axes) == 4
    query_view = render.choose_view(*render.aligned_pairs([(panels[0].position_a, panels[0].position_b)])[0],
                                    panels[0].tangles, "auto", rotation=np.eye(3))
    for ax in axes:
        assert ax.tangleidx_view == query_view                     # the query's camera, everywhere
        assert (ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()) == \
            (axes[0].get_xlim3d(), axes[0].get_ylim3d(), axes[0].get_zlim3d())
    # the drawn end points are the aligned ones
    placed = render.aligned_pairs([(p.position_a, p.position_b) for p in panels])
    for d, (pa, pb) in zip(drawn, placed):
        ends = np.array([x.end for x in d])
        np.testing.assert_allclose(ends[:21], pa[body.SEGMENT_END], atol=1e-12)
        np.testing.assert_allclose(ends[21:], pb[body.SEGMENT_END], atol=1e-12)
    # without sharing, panels choose their own cameras (this set has more than one)
    fig2, _ = render.contact_sheet(panels, shared=False, panel_size=(300, 340))
    assert len({(ax.tangleidx_view.elev, ax.tangleidx_view.azim) for ax in fig2.tangleidx_axes}) > 1


def _label_boxes(fig, ax):
    r = fig.canvas.get_renderer()
    return {c: t.get_window_extent(r) for c, t in ax.tangleidx_labels.items()}


def test_heads_are_discs_round_the_head_bone(samples_dir, tmp_path):
    a, b = frame(samples_dir, "apart", 30)
    fig, _ = render.posture_figure(a, b, None, [], size=(500, 500))
    ax = fig.tangleidx_axes
    rot = render.up_rotation(a, b)
    for char, pos in (("A", a @ rot.T), ("B", b @ rot.T)):
        disc, centre, radius = ax.tangleidx_heads[char]
        J = body.JOINT_INDEX
        np.testing.assert_allclose(centre, 0.5 * (pos[J["head"]] + pos[J["head_end"]]), atol=1e-12)
        # a head is about an eighth of a body: radius 4.5 % of the standing height (covering the bone)
        assert radius == pytest.approx(max(render.HEAD_RADIUS * render.standing_height(pos),
                                           0.55 * np.linalg.norm(pos[J["head_end"]] - pos[J["head"]])))
        assert 0.03 < radius / render.standing_height(pos) < 0.08
        ring = disc.get_paths() if hasattr(disc, "get_paths") else None
        assert ring is not None
    img = read_png(render.save_figure(fig, tmp_path / "heads.png"))
    # the discs' fill: light tints at 90 % over white; a few hundred pixels each at this size
    for char in "AB":
        tint = 0.9 * np.asarray(to_rgb(render.COLOR_HEAD[char])) + 0.1
        assert int((np.abs(img[..., :3] - tint) < 0.03).all(axis=-1).sum()) > 100, char


@pytest.mark.parametrize("clip,f,view,size", [("hug", 60, "auto", (1000, 1000)),
                                              ("headlock", 60, "front", (1000, 1000)),
                                              ("piggyback", 30, "auto", (400, 400)),
                                              ("walk_assist", 46, "auto", (400, 400)),
                                              ("front_headlock", 19, "side", (500, 400))])
def test_labels_clear_of_title_and_each_other_and_drawn(samples_dir, tmp_path, clip, f, view, size):
    a, b = frame(samples_dir, clip, f)
    fig, _ = render.posture_figure(a, b, describe(a[None], b[None]), tangled_segments(a, b),
                                   title=f"{clip}@{f / 30:.1f} (clip {clip}, frame {f}, {f / 30:.3f} s)",
                                   view=view, size=size)
    path = render.save_figure(fig, tmp_path / "p.png")     # positions as drawn in the file
    ax = fig.tangleidx_axes
    r = fig.canvas.get_renderer()
    title = fig.tangleidx_title.get_window_extent(r)
    boxes = _label_boxes(fig, ax)
    assert set(boxes) == {"A", "B"}
    for c, box in boxes.items():
        assert not box.overlaps(title), c
        assert 0 <= box.x0 and box.x1 <= size[0] and 0 <= box.y0 and box.y1 <= size[1], c
    assert not boxes["A"].overlaps(boxes["B"])
    img = read_png(path)
    h = img.shape[0]
    for c, colour in (("A", render.COLOR_A), ("B", render.COLOR_B)):
        box = boxes[c]
        crop = img[int(h - box.y1):int(h - box.y0) + 1, int(box.x0):int(box.x1) + 1]
        assert colour_pixels(crop, colour) > 10, f"label {c} is not in the PNG"
