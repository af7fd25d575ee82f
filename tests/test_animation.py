"""Tests of SPAN parsing (tangleidx.refs.parse_span), tangleidx.animation (GIFs and frame
strips) and `render INDEX SPAN` / `query --render DIR --animate`.

The GIFs are read back with Pillow: frame count, per-frame durations against the clip's frame
time, and what a frame shows (the tangle colour appears once the hold has formed).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from hypothesis import given, settings, strategies as st  # noqa: E402
from PIL import Image  # noqa: E402

from tangleidx import animation, render  # noqa: E402
from tangleidx.errors import RefError  # noqa: E402
from tangleidx.index import open_index  # noqa: E402
from tangleidx.refs import is_span, parse_span  # noqa: E402

from clitools import one_line_error, run  # noqa: E402


@pytest.fixture(scope="module")
def index(sample_index):
    idx = open_index(sample_index)
    yield idx
    idx.close()


# ----------------------------------------------------------------------------------- spans

def test_parse_span_forms():
    assert parse_span("hug:10-70") == parse_span(" hug:10-70 ")
    s = parse_span("hug:10-70")
    assert (s.clip, s.start, s.end, s.t0, s.t1) == ("hug", 10, 70, None, None)
    s = parse_span("hug@0.5-2")
    assert (s.clip, s.start, s.end, s.t0, s.t1) == ("hug", None, None, 0.5, 2.0)
    s = parse_span("take:2@a:1 - 5")              # the last ':' or '@' splits; spaces round '-'
    assert (s.clip, s.start, s.end) == ("take:2@a", 1, 5)
    assert parse_span("x@.5-2.").t0 == 0.5
    assert parse_span("x:7-7").end == 7          # one frame is a span too


@pytest.mark.parametrize("text,why", [
    ("hug", "expected CLIP:START-END"), (":1-2", "no clip name"), ("hug:3", "not a range"),
    ("hug:70-10", "comes after"), ("hug@2-1", "comes after"), ("hug:1.5-3", "whole numbers"),
    ("hug:-3-4", "not a range"), ("hug@1e-1-2", "not a range"), ("hug@1-x", "not a range"),
])
def test_parse_span_errors_are_one_line(text, why):
    with pytest.raises(RefError) as err:
        parse_span(text)
    msg = str(err.value)
    assert "\n" not in msg and why in msg and repr(text.strip()) in msg


def test_is_span_tells_spans_from_refs():
    for ref in ("hug:10", "hug@1.5", "a.bvh,b.bvh:3", "hug", "a-b:3", "hug:-3-4"):
        assert not is_span(ref), ref
    for span in ("hug:10-20", "a-b:3-4", "hug@0.5-1", "x:y@1-2"):
        assert is_span(span), span


@settings(max_examples=40, deadline=None)
@given(st.text(alphabet="ab:@-_.", min_size=1, max_size=8), st.integers(0, 10**6), st.integers(0, 10**6))
def test_parse_span_round_trip(clip, a, b):
    lo, hi = min(a, b), max(a, b)
    if not clip.strip():
        return
    s = parse_span(f"{clip}:{lo}-{hi}")
    assert (s.clip, s.start, s.end) == (clip.strip(), lo, hi)


def test_resolve_span_frames_and_seconds(index):
    c = index.clip("hug")
    s = animation.resolve_span(index, "hug:10-20")
    np.testing.assert_array_equal(s.frames, np.arange(10, 21))
    assert s.frame_time == pytest.approx(c.frame_time)
    t = animation.resolve_span(index, "hug@0.5-1")
    # nearest frames to 0.5 s and 1 s at 30 fps: 15 and 30
    np.testing.assert_array_equal(t.frames, np.arange(round(0.5 / c.frame_time), round(1.0 / c.frame_time) + 1))
    with pytest.raises(RefError, match="out of range"):
        animation.resolve_span(index, f"hug:0-{c.n_frames}")
    with pytest.raises(RefError, match="did you mean hug"):
        animation.resolve_span(index, "hugg:0-3")
    around = animation.span_around(index, "hug", 2, seconds=0.5)
    assert around.frames[0] == 0 and around.frames[-1] == 2 + round(0.5 / c.frame_time)   # cut at the start


# ----------------------------------------------------------------------------- durations

@settings(max_examples=50, deadline=None)
@given(st.integers(1, 400), st.sampled_from([1 / 24, 1 / 25, 1 / 30, 1 / 60, 1 / 120, 0.04, 0.1]))
def test_gif_durations_keep_the_clip_time(n, dt):
    d = animation.gif_durations(n, dt)
    assert len(d) == n and all(x % 10 == 0 for x in d)           # whole centiseconds
    starts = np.concatenate([[0], np.cumsum(d)])
    # every frame starts within half a centisecond of its time (rounding the running total)
    assert np.abs(starts - 1000 * dt * np.arange(n + 1)).max() <= 5 + 1e-6


# ------------------------------------------------------------------------------------ GIFs

def gif_frames(path):
    im = Image.open(path)
    durations, frames = [], []
    for k in range(im.n_frames):
        im.seek(k)
        durations.append(im.info["duration"])
        frames.append(np.asarray(im.convert("RGB"), dtype=np.float64) / 255.0)
    return im.n_frames, durations, frames


def tangle_pixels(img):
    return int((np.abs(img - np.asarray([0xD5, 0x5E, 0x00]) / 255.0) < 0.08).all(axis=-1).sum())


def test_cli_render_span_gif_frames_and_timing(sample_index, index, tmp_path):
    out = tmp_path / "hl.gif"
    result = run(["render", sample_index, "headlock:16-28", "-o", out, "--size", "240x280"])
    assert result.exit_code == 0, result.stderr
    assert out.read_bytes()[:6] in animation.GIF_MAGIC
    n, durations, frames = gif_frames(out)
    assert n == 13                                               # frames 16..28, both included
    dt = index.clip("headlock").frame_time
    assert durations == animation.gif_durations(13, dt)
    assert abs(sum(durations) - 13 * dt * 1000) <= 5             # the clip's own pace
    assert frames[0].shape == (280, 240, 3)
    assert f"(13 frames, {sum(durations) / 1000:.2f} s; view auto" in result.stderr
    # the hold forms in this span: no tangle colour at frame 16, plenty at frame 28
    assert tangle_pixels(frames[0]) < 20
    assert tangle_pixels(frames[-1]) > 100       # a dozen marked bones, 3-9 px wide at this size
    # frames differ from each other (it moves; the time in the title changes)
    assert all(np.abs(frames[k] - frames[k + 1]).max() > 0.1 for k in range(n - 1))


def test_draw_animation_one_camera_for_the_span(samples_dir, tmp_path):
    from tangleidx.skeleton import load_character
    a = load_character(samples_dir / "hug_A.bvh").positions[20:26]
    b = load_character(samples_dir / "hug_B.bvh").positions[20:26]
    anim = animation.draw_animation(a, b, np.arange(20, 26), 1 / 30, tmp_path / "h.gif", name="hug",
                                    size=(240, 260))
    from tangleidx.descriptor import describe, tangled_segments
    k = int(np.argmax(describe(a, b).mass.sum(axis=1)))         # the most tangled frame's view
    assert anim.view == render.choose_view(a[k], b[k], tangled_segments(a[k], b[k]), "auto")
    assert anim.durations == animation.gif_durations(6, 1 / 30)
    with pytest.raises(render.InputError, match="do not match"):
        animation.draw_animation(a, b[:3], np.arange(6), 1 / 30, tmp_path / "x.gif")


def test_cli_render_span_strip(sample_index, tmp_path):
    out = tmp_path / "strip.png"
    result = run(["render", sample_index, "headlock@0.5-1.5", "-o", out])
    assert result.exit_code == 0, result.stderr
    assert "a strip of 8 frames" in result.stderr
    img = np.asarray(Image.open(out).convert("RGB"))
    # 8 panels in rows of at most 4: 2 rows of 4, plus the title band
    assert img.shape == (2 * animation.STRIP_PANEL[1] + 40, 4 * animation.STRIP_PANEL[0], 3)


def test_cli_render_span_errors(sample_index, tmp_path):
    cases = [(["render", sample_index, "hug:3", "-o", tmp_path / "x.gif"], "a GIF shows a SPAN"),
             (["render", sample_index, "hug:3-9999", "-o", tmp_path / "x.gif"], "out of range"),
             (["render", sample_index, "hug:9-3", "-o", tmp_path / "x.gif"], "comes after"),
             (["render", sample_index, "nope:1-3", "-o", tmp_path / "x.gif"], "no clip 'nope'"),
             (["render", sample_index, "hug:1-3", "-o", tmp_path / "x.bmp"], "unsupported format '.bmp'"),
             (["render", sample_index, "hug:1-3", "-o", tmp_path / "no" / "x.gif"], "does not exist")]
    for args, text in cases:
        result = run(args)
        assert result.exit_code == 2, (args, result.stderr)
        assert text in one_line_error(result), (args, result.stderr)
    assert not list(tmp_path.iterdir())


def test_cli_query_render_animate(sample_index, index, tmp_path, monkeypatch):
    # 0.1 s either side instead of 0.5 (7 frames, not 31): the same code path, a fifth of the time
    monkeypatch.setattr(animation, "ANIMATE_AROUND", 0.1)
    folder = tmp_path / "q"
    result = run(["query", sample_index, "hug:60", "-k", "1", "--exclude-clip", "--render", folder, "--animate"])
    assert result.exit_code == 0, result.stderr
    gifs = sorted(p.name for p in folder.glob("*.gif"))
    assert gifs == ["query-hug_60-01.gif"]
    assert "and 1 result picture and 1 animation" in result.stderr
    for g in gifs:
        n, durations, frames = gif_frames(folder / g)
        assert frames[0].shape == (animation.ANIMATE_SIZE[1], animation.ANIMATE_SIZE[0], 3)
        # the result's frame +- 0.1 s (3 frames at 30 fps), cut at the clip's ends
        assert 4 <= n <= 7
        assert abs(sum(durations) - 1000 * n / 30) <= 5
    result = run(["query", sample_index, "hug:60", "--animate"])
    assert result.exit_code == 2 and "--animate needs --render" in result.stderr
