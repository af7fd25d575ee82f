"""Tests of tangleidx.viewer and `tangleidx view`: the page's data against the library
(positions placed as the contact sheet places them, the marked bones, the camera), that the page is
self-contained, and, in a real headless Chromium (Debian's package), that it loads without a
script error, paints the canvas, and that a scripted drag turns the camera and changes the picture.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from tangleidx import body, render, viewer  # noqa: E402
from tangleidx.descriptor import tangled_segments  # noqa: E402
from tangleidx.index import open_index  # noqa: E402
from tangleidx.refs import resolve_ref  # noqa: E402
from tangleidx.search import search  # noqa: E402
from tangleidx.skeleton import load_character  # noqa: E402

from clitools import one_line_error, run  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--hide-scrollbars", "--window-size=1200,900"]


@pytest.fixture(scope="module")
def index(sample_index):
    idx = open_index(sample_index)
    yield idx
    idx.close()


@pytest.fixture(scope="module")
def page(index, tmp_path_factory):
    q = resolve_ref(index, "headlock:40")
    hits = search(index, q.table, k=3, exclude_clip="headlock")
    data = viewer.viewer_data(index, q, hits, seconds=0.5)
    path = tmp_path_factory.mktemp("viewer") / "report.html"
    path.write_text(viewer.viewer_html(data), encoding="utf-8")
    return q, hits, data, path


def positions(samples_dir, clip, frames):
    a = load_character(samples_dir / f"{clip}_A.bvh").positions[frames]
    b = load_character(samples_dir / f"{clip}_B.bvh").positions[frames]
    return a, b


def test_viewer_data_panels_windows_and_placement(page, samples_dir, index):
    q, hits, data, _ = page
    assert len(data["panels"]) == 1 + len(hits) == 4
    dt = index.clip("headlock").frame_time
    k = round(0.5 / dt)                                        # 15 frames either side at 30 fps
    query = data["panels"][0]
    assert query["frames"] == list(range(40 - k, 40 + k + 1)) and query["frames"][query["match"]] == 40
    # match frames placed exactly as the contact sheet places them (to the page's rounding)
    pairs = [positions(samples_dir, "headlock", 40)] + [positions(samples_dir, h.clip, h.frame) for h in hits]
    placed = render.aligned_pairs(pairs)
    step = 10.0 ** -viewer._decimals(data["height"])
    for p, (pa, pb), h in zip(data["panels"], placed, [None] + hits):
        m = p["match"]
        got_a = np.asarray(p["a"][m]).reshape(22, 3)
        got_b = np.asarray(p["b"][m]).reshape(22, 3)
        np.testing.assert_allclose(got_a, pa, atol=step)       # rounded to the page's decimals
        np.testing.assert_allclose(got_b, pb, atol=step)
        if h is not None:
            assert p["frames"][m] == h.frame and p["similarity"] == pytest.approx(h.similarity)
        # marked bones per frame: bone_grades of bone_shares
        a, b = (positions(samples_dir, p["clip"], p["frames"][m]))
        sa, sb = render.bone_shares(a, b, tangled_segments(a, b))
        assert p["grades"][m] == list(render.bone_grades(sa)) + list(render.bone_grades(sb))
    # the whole clip window moves with its match frame's placement: bone lengths are kept
    for p in data["panels"]:
        first = np.asarray(p["a"][0]).reshape(22, 3)
        a, _ = positions(samples_dir, p["clip"], p["frames"][0])
        lengths = lambda x: np.linalg.norm(x[body.SEGMENT_END] - x[body.SEGMENT_START], axis=1)  # noqa: E731
        np.testing.assert_allclose(lengths(first), lengths(a), atol=2 * step)
    qa, qb = placed[0]
    cam = render.choose_view(qa, qb, tangled_segments(*pairs[0]), "auto", rotation=np.eye(3))
    assert data["camera"] == {"elev": pytest.approx(cam.elev), "azim": pytest.approx(cam.azim)}


def test_page_is_self_contained(page):
    *_, path = page
    text = path.read_text(encoding="utf-8")
    assert "://" not in text                          # no URL of any kind: nothing to fetch
    assert not re.search(r"<(script|link|img|iframe)[^>]*\b(src|href)=", text)
    m = re.search(r'<script id="tangleidx-data" type="application/json">(.*?)</script>', text, re.S)
    data = json.loads(m.group(1))
    assert data["format"] == 1 and len(data["panels"]) == 4


def test_cli_view_writes_the_page_and_refuses_bad_output(sample_index, tmp_path):
    out = tmp_path / "v.html"
    result = run(["view", sample_index, "hug@2.0", "-k", "2", "--exclude-clip", "--seconds", "0.2", "-o", out])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    assert f"wrote {out} (the query and 2 results" in result.stderr
    text = out.read_text(encoding="utf-8")
    assert "<title>query hug@2.0: 2 results</title>" in text
    for args, msg in ((["-o", tmp_path / "v.png"], "name it .html"),
                      (["-o", tmp_path / "no" / "v.html"], "does not exist")):
        result = run(["view", sample_index, "hug@2.0", *args])
        assert result.exit_code == 2 and msg in one_line_error(result)
    result = run(["view", sample_index, "nosuch:3", "-o", tmp_path / "w.html"])
    assert result.exit_code == 2 and "no clip 'nosuch'" in one_line_error(result)
    assert not (tmp_path / "w.html").exists()


# ------------------------------------------------------------------------------ browser

def chromium(url: str, workdir: Path, name: str) -> tuple[str, np.ndarray]:
    """Load ``url`` headless; return the DOM after the scripts ran and the screenshot."""
    import matplotlib.image as mpimg

    shot = workdir / f"{name}.png"
    profile = workdir / f"profile-{name}"             # a new empty profile each time
    profile.mkdir()
    proc = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=4000",
                           f"--screenshot={shot}", "--dump-dom", url],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout, mpimg.imread(shot)[..., :3]


def root_attributes(dom: str) -> dict[str, str]:
    tag = re.search(r"<html[^>]*>", dom).group(0)
    return dict(re.findall(r'([\w-]+)="([^"]*)"', tag))


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (Debian: apt-get install chromium)")
def test_page_in_headless_chromium_loads_paints_and_turns(page, tmp_path):
    _, _, data, path = page
    url = path.resolve().as_uri()
    dom0, img0 = chromium(url, tmp_path, "still")
    dom1, img1 = chromium(url + "#drag=160,30", tmp_path, "turned")
    a0, a1 = root_attributes(dom0), root_attributes(dom1)
    for attrs in (a0, a1):
        assert attrs.get("data-status") == "ready", attrs          # the script ran to its end
        assert "data-errors" not in attrs, attrs["data-errors"]    # no script error on the page
        # the first canvas (320x360 CSS px) shows two skeletons and a floor: thousands of pixels
        assert int(attrs["data-ink"]) > 5000, attrs
    # the camera starts at the query's auto view; the drag turns it by 0.5 degree per pixel
    elev, azim = (float(x) for x in a0["data-camera"].split(","))
    assert elev == pytest.approx(data["camera"]["elev"], abs=0.05)
    assert azim == pytest.approx(data["camera"]["azim"] % 360, abs=0.05)
    elev1, azim1 = (float(x) for x in a1["data-camera"].split(","))
    assert azim1 == pytest.approx((azim - 80.0) % 360, abs=0.05)
    assert elev1 == pytest.approx(min(89.0, elev + 15.0), abs=0.05)
    # the screenshots: not blank, and the turn changed the picture
    for img in (img0, img1):
        assert float(img.var()) > 1e-3 and int((img < 0.9).any(axis=-1).sum()) > 20000
    changed = np.abs(img0 - img1).max(axis=-1) > 0.1
    assert changed.mean() > 0.01, changed.mean()


def test_viewer_of_a_file_pair_ref(sample_index, samples_dir, tmp_path):
    ref = f"{samples_dir / 'hug_A.bvh'},{samples_dir / 'hug_B.bvh'}:60"
    out = tmp_path / "pair.html"
    result = run(["view", sample_index, ref, "-k", "1", "--seconds", "0.1", "-o", out])
    assert result.exit_code == 0, result.stderr
    text = out.read_text(encoding="utf-8")
    data = json.loads(re.search(r'<script id="tangleidx-data" type="application/json">(.*?)</script>',
                                text, re.S).group(1))
    q = data["panels"][0]
    assert q["clip"] is None and q["frames"][q["match"]] == 60
    a, b = positions(samples_dir, "hug", 60)
    np.testing.assert_allclose(np.asarray(q["a"][q["match"]]).reshape(22, 3),
                               a @ render.up_rotation(a, b).T, atol=10.0 ** -viewer._decimals(data["height"]))
