"""Tests of tangleidx.sources: hashing, the unchanged-file check, loading a pair, one clock."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tangleidx.bvh_io import Motion, read_bvh, write_bvh
from tangleidx.errors import InputError, PairingError
from tangleidx.skeleton import load_character
from tangleidx.sources import (FRAME_TIME_RTOL, check_unchanged, file_sha256, hash_and_peek, load_pair,
                               same_clock)


@pytest.fixture()
def pair(samples_dir):
    return samples_dir / "headlock_A.bvh", samples_dir / "headlock_B.bvh"


def test_hash_is_sha256_and_peek_reads_the_frames_line(pair, tmp_path):
    data = pair[0].read_bytes()
    sha, frames = hash_and_peek(pair[0])
    assert sha == hashlib.sha256(data).hexdigest() == file_sha256(pair[0])
    assert frames == read_bvh(pair[0]).n_frames
    # A file bigger than one read block (1 MiB): the hash covers every block.
    big = tmp_path / "big.bvh"
    big.write_bytes(data + b" " * (3 << 20))
    assert file_sha256(big) == hashlib.sha256(big.read_bytes()).hexdigest()


def test_check_unchanged(pair, tmp_path):
    copy = tmp_path / "x_A.bvh"
    copy.write_bytes(pair[0].read_bytes())
    sha = file_sha256(copy)
    assert check_unchanged(str(copy), sha, "x", "A") == copy
    copy.write_bytes(pair[0].read_bytes() + b"\n")
    with pytest.raises(InputError, match="character A of clip 'x': contents changed since the index"):
        check_unchanged(copy, sha, "x", "A")
    copy.unlink()
    with pytest.raises(InputError, match="character A of clip 'x' is missing: file not found"):
        check_unchanged(copy, sha, "x", "A")


def test_load_pair_is_load_character_of_both_files(pair):
    a, b = (load_character(p) for p in pair)
    for stride in (1, 3):
        clip = load_pair(*pair, stride=stride)
        n = min(a.n_frames, b.n_frames)
        assert (clip.n_frames, clip.n_rows) == (n, -(-n // stride))
        # The same frames through the same kinematics: identical, bit for bit.
        assert np.array_equal(clip.pos_a, a.positions[:n:stride])
        assert np.array_equal(clip.pos_b, b.positions[:n:stride])
        assert (clip.mapping_a, clip.mapping_b, clip.frame_time) == (a.mapping, b.mapping, a.frame_time)


def test_load_pair_refuses_two_clocks(pair, tmp_path):
    mb = read_bvh(pair[1])
    fast = tmp_path / "fast_B.bvh"
    write_bvh(fast, Motion(skeleton=mb.skeleton, frames=mb.frames, frame_time=mb.frame_time / 4))
    with pytest.raises(PairingError, match="the two files of clip 'x' do not share a clock"):
        load_pair(pair[0], fast, name="x")


@settings(max_examples=50, deadline=None)
@given(st.floats(1e-4, 1.0), st.floats(-3.0, 3.0))
def test_same_clock_is_the_relative_tolerance(frame_time, k):
    """Frame times k tolerances apart are one clock when |k| < 1 (relative to the larger of
    the two, which moves the boundary by a factor 1 + 1e-4 only)."""
    other = frame_time * (1 + k * FRAME_TIME_RTOL)
    if abs(abs(k) - 1) > 0.01:      # 1% of a tolerance off the boundary: rounding cannot decide it
        assert same_clock(frame_time, other) == (abs(k) < 1)
    assert same_clock(frame_time, other) == same_clock(other, frame_time)
