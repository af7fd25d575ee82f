"""A labelled evaluation set of two-person holds: BVH pairs plus ``labels.csv``.

In: a seed, clips per kind, frames per clip. Out: ``<kind>_<nn>_A.bvh`` / ``_B.bvh`` pairs (30
fps, cm, Y up) and ``labels.csv`` (``clip,label``) in a folder, by :func:`generate` or
``python -m tangleidx.evalset OUT_DIR``; the same arguments give the same bytes. The clips are
posed with :mod:`tangleidx.samples`' machinery (rigs, torso angles, two-bone IK, contacts as
geometry in the partner's frame), one relationship held per clip (:data:`KINDS`; the side-stance
kinds differ in A's right arm only: the hard negatives of joint distance), each with its own
body proportions, a random rigid motion of the pair and 1-3 cm RMS joint noise. The kinds and
how they are made: docs/RETRIEVAL.md ("The evaluation set").
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..bvh_io import Motion, write_bvh
from ..errors import InputError
from ..kinematics import forward_kinematics
from ..samples import (FRAME_TIME, Body, Rig, cmu_rig, floor_xz, hang, mixamo_rig, neck_ring,
                      plant_legs, rotate, scene_front_headlock, scene_hug, scene_piggyback,
                      scene_walk_assist, unit, wave, yaw_matrix)
from .. import body as _body

__all__ = ["KINDS", "HARD_NEGATIVES", "DEFAULT_CLIPS", "DEFAULT_FRAMES", "DEFAULT_SEED",
           "NOISE_CM", "make_clip", "generate", "main"]

DEFAULT_CLIPS = 6          # clips per kind
DEFAULT_FRAMES = 40        # frames per clip
DEFAULT_SEED = 18
NOISE_CM = (1.0, 3.0)      # range of the per-clip RMS joint noise
LOOSE_EVERY = 3            # every third side_headlock clip (1, 4, ...) is a loose wrap


# ---------------------------------------------------------------------------------------
# Side stance: B at the origin facing +Z, A at B's left (+X)

def _held(rng: np.random.Generator, b: Body, t: np.ndarray, bend: float) -> None:
    """B stands (bend 0) or is bent forward (bend 1: about 60 degrees), swaying."""
    rig = b.rig
    f1, f2 = rng.uniform(0.4, 0.9, 2)
    p1, p2 = rng.uniform(0.0, 1.0, 2)
    sway = wave(t, 1.0, f1, p1)
    bob = wave(t, 1.0, f2, p2)
    root = floor_xz(3.0 * sway - 3.0 * bend, -6.0 * bend + 2.0 * bob,
               rig.standing_height - 2.0 - 9.0 * bend + 1.5 * bob)
    b.torso(root, yaw=rng.uniform(-8.0, 8.0) + 4.0 * sway, pitch=28.0 * bend + 3.0 * bob,
            roll=-2.0 * sway,
            spine=(30.0 * bend + 4.0 * bob, 4.0 * sway, 4.0 * sway + rng.uniform(-5.0, 5.0)),
            neck=(8.0 * bend, 3.0 * sway, 0.0),
            head=(-10.0 * bend - 4.0 * bob, 0.0, 6.0 * sway + rng.uniform(-10.0, 10.0)))
    w = rng.uniform(9.0, 15.0)
    plant_legs(b, {"l": np.array([w, 0.0, rng.uniform(-2.0, 6.0)]),
                    "r": np.array([-w, 0.0, rng.uniform(-18.0, 0.0)])}, 8.0 * bend)
    for side, ph in (("l", p1), ("r", p2)):
        hang(b, side, swing=15.0 * bend + wave(t, 5.0, f1, ph), abduct=rng.uniform(6.0, 14.0),
              bend=rng.uniform(15.0, 35.0))


# Where A's right shoulder sits about B's neck (ring angle from B's left side, degrees, towards
# B's nape at 90; distance from B's neck axis, cm) per kind.
_SHOULDER = {
    "side_by_side": ((-25.0, -5.0), (30.0, 38.0)),
    "hand_on_back": ((-25.0, -5.0), (17.0, 22.0)),
    "neck_front": ((-25.0, -5.0), (17.0, 22.0)),
    "side_headlock": ((-25.0, -5.0), (17.0, 22.0)),
    "hand_on_shoulder": ((40.0, 70.0), (20.0, 26.0)),
    "arm_over_shoulders": ((40.0, 70.0), (20.0, 26.0)),
}


def _side(kind: str, rng: np.random.Generator, rig_a: Rig, rig_b: Rig, n: int,
          loose: bool = False) -> tuple[Body, Body]:
    t = np.arange(n) * FRAME_TIME
    a, b = Body(rig_a, n), Body(rig_b, n)
    # Side by side is standing: B upright or nearly (bent over, B's head would hang beside A's arm).
    _held(rng, b, t, rng.uniform(0.0, 0.3 if kind == "side_by_side" else 0.9))
    ring = neck_ring(b, np.broadcast_to([1.0, 0.0, 0.0], (n, 3)))
    (th0, th1), (r0, r1) = _SHOULDER[kind]
    fa, pa = rng.uniform(0.5, 1.0), rng.uniform()
    squeeze = wave(t, 1.0, fa, pa)
    th_s = rng.uniform(th0, th1)
    shoulder = ring.at(th_s + 4.0 * squeeze, rng.uniform(r0, r1) + 1.0 * squeeze,
                       rng.uniform(-6.0, 0.0))
    lean = rng.uniform(0.0, 15.0)
    args = dict(yaw=rng.uniform(-25.0, 10.0) + 3.0 * wave(t, 1.0, 0.4, pa), pitch=6.0 + 0.5 * lean,
                roll=0.5 * lean, spine=(8.0 + 0.5 * lean + 2.0 * squeeze, 0.6 * lean, rng.uniform(-8.0, 0.0)),
                neck=(5.0, -4.0, rng.uniform(0.0, 10.0)), head=(5.0, -5.0, rng.uniform(-10.0, 10.0)))
    a.torso(np.zeros((n, 3)), **args)
    root = shoulder - a.canon("r_shoulder")
    stand = rig_a.standing_height
    root[:, 1] = np.clip(root[:, 1], stand - 35.0, stand - 3.0)
    a.torso(root, **args)
    w = rng.uniform(10.0, 16.0)
    feet = {s: root[0] + rotate(yaw_matrix(float(a.yaw[0])), [g * w, 0.0, rng.uniform(-8.0, 12.0)])
            for s, g in (("l", 1.0), ("r", -1.0))}
    for s in feet:
        feet[s] = np.array([feet[s][0], 0.0, feet[s][2]])
    plant_legs(a, feet, a.yaw, knee_out=0.3)
    hang(a, "l", swing=wave(t, 6.0, fa, pa), abduct=rng.uniform(6.0, 14.0), bend=rng.uniform(15.0, 35.0))
    Cb = b.frame()
    wob = wave(t, 1.0, rng.uniform(0.6, 1.2), rng.uniform())
    if kind == "side_by_side":
        # The right arm hangs, a little forward and close to A's side.
        hang(a, "r", swing=rng.uniform(5.0, 25.0) + 5.0 * wob, abduct=rng.uniform(0.0, 6.0),
              bend=rng.uniform(15.0, 35.0))
    elif kind == "hand_on_back":
        # The right hand rests on B's upper back, below the neck, on the near side.
        th = th_s + rng.uniform(70.0, 95.0) + 4.0 * wob
        wrist = ring.at(th, 15.0, rng.uniform(-20.0, -14.0))
        a.arm("r", wrist, unit(ring.direction(th_s) - ring.n), ring.at(th + 30.0, 15.0, -18.0) - wrist,
              ring.c - wrist)
    elif kind == "neck_front":
        # Elbow in front of the throat, wrist at the far side, the hand pointing away.
        th = th_s - rng.uniform(125.0, 145.0) + 4.0 * wob
        wrist = ring.at(th, 13.0 + wob, 2.0)
        a.arm("r", wrist, ring.direction(th_s - 70.0), ring.at(th - 10.0, 26.0, 2.0) - wrist,
              ring.n)
    elif kind == "side_headlock":
        # Round the front of the throat, the far side and behind the nape (a loose wrap stops
        # at the far side, further off the neck).
        if loose:
            th, rad, tip, pole = th_s - rng.uniform(185.0, 200.0), rng.uniform(17.0, 21.0), -30.0, -95.0
        else:
            th, rad, tip, pole = th_s - rng.uniform(235.0, 260.0), rng.uniform(10.0, 13.0), -60.0, -115.0
        th = th + 5.0 * wob
        wrist = ring.at(th, rad - 1.0 * wob, 2.0)
        a.arm("r", wrist, ring.direction(th_s + pole), ring.at(th + tip, rad - 0.5, 4.0) - wrist,
              ring.c - wrist)
    elif kind == "hand_on_shoulder":
        wrist = b.canon("l_shoulder") + rotate(Cb, [1.0 + wob, 7.0, rng.uniform(-5.0, -1.0)])
        a.arm("r", wrist, rotate(Cb, [1.0, -0.5, -0.3]), rotate(Cb, [-0.3, -0.3, 0.9]),
              rotate(Cb, [0.0, -1.0, 0.0]))
    elif kind == "arm_over_shoulders":
        wrist = b.canon("r_shoulder") + rotate(Cb, [rng.uniform(5.0, 9.0), -6.0 + wob, 11.0])
        a.arm("r", wrist, rotate(Cb, [-0.3, 0.7, -0.6]), rotate(Cb, [0.8, -0.5, 0.2]),
              rotate(Cb, [0.0, 0.0, -1.0]))
    else:
        raise KeyError(kind)
    return a, b


# ---------------------------------------------------------------------------------------
# Face to face

def _handshake(rng: np.random.Generator, rig_a: Rig, rig_b: Rig, n: int) -> tuple[Body, Body]:
    t = np.arange(n) * FRAME_TIME
    a, b = Body(rig_a, n), Body(rig_b, n)
    half = rng.uniform(40.0, 50.0)
    height = rng.uniform(92.0, 108.0)
    pump = wave(t, rng.uniform(2.0, 4.0), rng.uniform(1.8, 2.6), rng.uniform())
    meet = floor_xz(rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0), height) + pump[:, None] * np.array([0, 1.0, 0])
    for body, sgn, ph in ((a, 1.0, rng.uniform()), (b, -1.0, rng.uniform())):
        rig = body.rig
        shift = wave(t, 1.0, rng.uniform(0.5, 1.0), ph)
        yaw = (0.0 if sgn > 0 else 180.0) + rng.uniform(-12.0, 12.0)
        root = floor_xz(14.0 * sgn + rng.uniform(-3.0, 3.0) + 2.0 * shift, -sgn * half,
                   rig.standing_height - rng.uniform(2.0, 5.0))
        body.torso(root, yaw=yaw + 3.0 * shift, pitch=rng.uniform(2.0, 8.0), roll=2.0 * shift,
                   spine=(rng.uniform(2.0, 8.0), 0.0, rng.uniform(4.0, 12.0)),
                   neck=(-3.0, 0.0, 0.0), head=(rng.uniform(0.0, 8.0), 0.0, 6.0 * shift))
        w = rng.uniform(9.0, 14.0)
        off = {s: root[0] + rotate(yaw_matrix(yaw), [g * w, 0.0, rng.uniform(-10.0, 8.0)])
               for s, g in (("l", 1.0), ("r", -1.0))}
        plant_legs(body, {s: np.array([p[0], 0.0, p[2]]) for s, p in off.items()}, yaw)
        hang(body, "l", swing=rng.uniform(-5.0, 10.0), abduct=rng.uniform(6.0, 12.0),
              bend=rng.uniform(15.0, 30.0))
        body.arm("r", meet + np.array([-2.5 * sgn, 0.0, -8.0 * sgn]),
                 np.broadcast_to([-0.4 * sgn, -1.0, -0.3 * sgn], (n, 3)),
                 np.broadcast_to(unit([0.08 * sgn, -0.12, sgn]), (n, 3)),
                 np.broadcast_to([sgn, 0.0, 0.0], (n, 3)))
    return a, b


def _window(scene: Callable, first_held: int) -> Callable:
    """A kind made of a window of a sample scene's held phase (from frame ``first_held``)."""
    def make(rng: np.random.Generator, rig_a: Rig, rig_b: Rig, n: int) -> tuple[Body, Body]:
        a, b = scene(rig_a, rig_b)
        last = a.n - n
        if last < first_held:
            raise InputError(f"at most {a.n - first_held} frames per clip of kind {scene.__name__[6:]!r}, "
                             f"asked for {n}")
        start = int(rng.integers(first_held, last + 1))
        return _sliced(a, start, n), _sliced(b, start, n)
    return make


def _sliced(b: Body, start: int, n: int) -> Body:
    """Frames start .. start + n - 1 of a posed body, as a body of n frames."""
    names = b.rig.skeleton.names
    worlds = [b.world(j)[start:start + n] for j in range(len(names))]   # all read before any is set
    out = Body(b.rig, n)
    out.root[:] = b.root[start:start + n]
    for name, R in zip(names, worlds):
        out.set_world(name, R)
    out.yaw = b.yaw[start:start + n].copy()
    return out


#: kind -> function (rng, rig_a, rig_b, n_frames) -> (Body A, Body B).
KINDS: dict[str, Callable] = {
    "side_by_side": lambda rng, ra, rb, n: _side("side_by_side", rng, ra, rb, n),
    "hand_on_back": lambda rng, ra, rb, n: _side("hand_on_back", rng, ra, rb, n),
    "neck_front": lambda rng, ra, rb, n: _side("neck_front", rng, ra, rb, n),
    "side_headlock": lambda rng, ra, rb, n: _side("side_headlock", rng, ra, rb, n),
    "hand_on_shoulder": lambda rng, ra, rb, n: _side("hand_on_shoulder", rng, ra, rb, n),
    "arm_over_shoulders": lambda rng, ra, rb, n: _side("arm_over_shoulders", rng, ra, rb, n),
    "handshake": _handshake,
    "hug": _window(scene_hug, 38),
    "front_headlock": _window(scene_front_headlock, 30),
    "piggyback": _window(scene_piggyback, 0),
    "walk_assist": _window(scene_walk_assist, 0),
}

#: (label, label) pairs that joint-position distance confuses and topology should not.
HARD_NEGATIVES = (("neck_front", "side_headlock"), ("hand_on_shoulder", "arm_over_shoulders"),
                  ("side_by_side", "side_headlock"), ("hand_on_back", "side_headlock"))


def is_loose(kind: str, number: int) -> bool:
    """Whether clip ``number`` (0-based) of ``kind`` is a loose, near-threshold wrap."""
    return kind == "side_headlock" and number % LOOSE_EVERY == 1


# ---------------------------------------------------------------------------------------
# Clips: rigs, rigid motion, noise

def _rig(rng: np.random.Generator, family: str) -> Rig:
    make = mixamo_rig if family == "mixamo" else cmu_rig
    return make(rng.uniform(0.88, 1.08), hips=rng.uniform(0.94, 1.1), arms=rng.uniform(0.93, 1.05))


def _move(bodies: Sequence[Body], rng: np.random.Generator) -> None:
    """Turn both bodies about the vertical through the origin and shift them on the floor: a
    random rigid motion plus a slow drift of up to 20 degrees and 30 cm over the clip."""
    n = bodies[0].n
    u = np.linspace(0.0, 1.0, n)
    yaw = rng.uniform(0.0, 360.0) + rng.uniform(-20.0, 20.0) * u
    shift = rng.uniform(-250.0, 250.0, 2)[None, :] + rng.uniform(-30.0, 30.0, 2)[None, :] * u[:, None]
    R = yaw_matrix(yaw)
    for b in bodies:
        names = b.rig.skeleton.names
        worlds = [b.world(j) for j in range(len(names))]     # all read before any is set
        for name, W in zip(names, worlds):
            b.set_world(name, R @ W)
        root = rotate(R, b.root)
        root[:, 0] += shift[:, 0]
        root[:, 2] += shift[:, 1]
        b.root[:] = root


def _canonical_columns(rig: Rig) -> np.ndarray:
    return np.array([rig.joint(rig.canon[j]) for j in _body.JOINTS])


def _noisy(b: Body, rng: np.random.Generator, rms_cm: float) -> Motion:
    """The body's motion with Gaussian noise on every channel, scaled so that the canonical
    joints move by ``rms_cm`` (RMS over joints and frames)."""
    clean = b.motion()
    sk = clean.skeleton
    z = rng.standard_normal(clean.frames.shape)
    cols = _canonical_columns(b.rig)
    p0 = forward_kinematics(sk, clean.frames)[:, cols]
    # Small angles: the displacement grows linearly with the noise, so one trial scale finds it.
    trial = 0.5
    p1 = forward_kinematics(sk, clean.frames + trial * z)[:, cols]
    rms = float(np.sqrt(np.mean(np.sum((p1 - p0) ** 2, axis=-1))))
    frames = clean.frames + (trial * rms_cm / rms) * z
    return Motion(skeleton=sk, frames=frames, frame_time=clean.frame_time)


def make_clip(kind: str, number: int, n_frames: int = DEFAULT_FRAMES,
              seed: int = DEFAULT_SEED) -> tuple[Motion, Motion]:
    """Clip ``number`` of ``kind``: the BVH motions of A and B (deterministic in the arguments)."""
    if kind not in KINDS:
        raise KeyError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
    k = list(KINDS).index(kind)
    rng = np.random.default_rng([seed, k, number])
    family = "mixamo" if kind == "hug" and number % 2 == 1 else "cmu"
    rig_a, rig_b = _rig(rng, family), _rig(rng, family)
    if kind == "side_headlock":
        a, b = _side(kind, rng, rig_a, rig_b, n_frames, loose=is_loose(kind, number))
    else:
        a, b = KINDS[kind](rng, rig_a, rig_b, n_frames)
    _move((a, b), rng)
    noise = rng.uniform(*NOISE_CM)
    return _noisy(a, rng, noise), _noisy(b, rng, noise)


def clip_name(kind: str, number: int) -> str:
    return f"{kind}_{'loose_' if is_loose(kind, number) else ''}{number:02d}"


def generate(out_dir: str | Path, clips: int = DEFAULT_CLIPS, n_frames: int = DEFAULT_FRAMES,
             seed: int = DEFAULT_SEED, kinds: Sequence[str] | None = None) -> list[Path]:
    """Write ``clips`` clips of every kind (or of ``kinds``) and ``labels.csv`` into ``out_dir``.

    Returns the written paths (A, B per clip, then labels.csv).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, lines = [], ["clip,label"]
    for kind in (kinds or list(KINDS)):
        for number in range(clips):
            name = clip_name(kind, number)
            for tag, motion in zip("AB", make_clip(kind, number, n_frames, seed)):
                written.append(write_bvh(out / f"{name}_{tag}.bvh", motion))
            lines.append(f"{name},{kind}")
    labels = out / "labels.csv"
    labels.write_text("\n".join(lines) + "\n", encoding="utf-8")
    written.append(labels)
    return written
