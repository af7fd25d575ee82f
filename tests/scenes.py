"""Hand-built two-character scenes for the topology tests.

In: nothing but a few geometric parameters. Out: canonical postures, (22, 3) float64 arrays in
metres in ``body.JOINTS`` order (z up, a standing body faces +y, so its right side is +x), and
pairs ``(A, B)`` of them for characters A and B. Stack pairs of scenes with :func:`frames` to get
the (F, 22, 3) arrays ``tangleidx.describe`` takes.

Every scene is plain geometry: a standing body, then limbs laid on circles and helices.
"""

from __future__ import annotations

import numpy as np

from tangleidx import body

J = body.JOINT_INDEX

# A standing body, feet on the floor (z = 0), facing +y, arms hanging; metres.
_STANDING = {
    "pelvis": (0.0, 0.0, 1.00), "spine": (0.0, 0.0, 1.15), "chest": (0.0, 0.0, 1.35),
    "neck": (0.0, 0.0, 1.50), "head": (0.0, 0.0, 1.60), "head_end": (0.0, 0.0, 1.78),
    "l_shoulder": (-0.18, 0.0, 1.45), "l_elbow": (-0.22, 0.0, 1.17),
    "l_wrist": (-0.24, 0.0, 0.93), "l_hand_end": (-0.24, 0.0, 0.85),
    "r_shoulder": (0.18, 0.0, 1.45), "r_elbow": (0.22, 0.0, 1.17),
    "r_wrist": (0.24, 0.0, 0.93), "r_hand_end": (0.24, 0.0, 0.85),
    "l_hip": (-0.10, 0.0, 0.95), "l_knee": (-0.10, 0.02, 0.52),
    "l_ankle": (-0.10, 0.0, 0.10), "l_foot_end": (-0.10, 0.16, 0.02),
    "r_hip": (0.10, 0.0, 0.95), "r_knee": (0.10, 0.02, 0.52),
    "r_ankle": (0.10, 0.0, 0.10), "r_foot_end": (0.10, 0.16, 0.02),
}

ARM = {"l": ("l_shoulder", "l_elbow", "l_wrist", "l_hand_end"),
       "r": ("r_shoulder", "r_elbow", "r_wrist", "r_hand_end")}
# The 9 joints of path l_hand-r_hand, in path order.
HAND_TO_HAND = ("l_hand_end", "l_wrist", "l_elbow", "l_shoulder", "chest",
                "r_shoulder", "r_elbow", "r_wrist", "r_hand_end")


def standing() -> np.ndarray:
    """A standing body at the origin facing +y, (22, 3) metres."""
    return np.array([_STANDING[name] for name in body.JOINTS], dtype=np.float64)


def t_pose() -> np.ndarray:
    """Standing with both arms held out sideways at shoulder height."""
    p = standing()
    for side, sx in (("l", -1.0), ("r", 1.0)):
        for name, reach in zip(ARM[side], (0.18, 0.46, 0.72, 0.80)):
            p[J[name]] = (sx * reach, 0.0, 1.45)
    return p


def placed(posture: np.ndarray, yaw_deg: float = 0.0, at=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``posture`` turned by ``yaw_deg`` about the vertical axis through the origin, then moved by ``at``."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return posture @ rot.T + np.asarray(at, dtype=np.float64)


def placed_pair(pair: tuple[np.ndarray, np.ndarray], yaw_deg: float, at) -> tuple[np.ndarray, np.ndarray]:
    """Both postures of a scene turned and moved together (see :func:`placed`)."""
    return placed(pair[0], yaw_deg, at), placed(pair[1], yaw_deg, at)


def frames(*pairs: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack scenes ``(A, B)`` into the (F, 22, 3) arrays of A and of B."""
    return np.stack([a for a, _ in pairs]), np.stack([b for _, b in pairs])


def circle_points(center, radius: float, start_deg: float, sweep_deg: float, count: int,
                  rise: float = 0.0) -> np.ndarray:
    """``count`` points on a horizontal circle (a helix if ``rise`` != 0) about a vertical axis.

    The points go counter-clockwise (seen from above) from angle ``start_deg`` over
    ``sweep_deg`` degrees, climbing ``rise`` metres in all. Returns (count, 3).
    """
    t = np.linspace(0.0, 1.0, count)
    ang = np.radians(start_deg + sweep_deg * t)
    c = np.asarray(center, dtype=np.float64)
    return np.stack([c[0] + radius * np.cos(ang), c[1] + radius * np.sin(ang), c[2] + rise * t], axis=1)


# --- the scenes ----------------------------------------------------------------------------

def apart(distance: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Two standing bodies face to face, ``distance`` metres apart."""
    return standing(), placed(standing(), 180.0, (0.0, distance, 0.0))


NECK_RADIUS = 0.16   # radius of the arm's wrap around B's neck axis (m)
NECK_HEIGHT = 1.51   # where the wrap starts (B's neck joint is at z = 1.50, its head joint at 1.60)
WRAP_RISE = 0.07     # how much the wrap climbs from the shoulder to the hand (m)
WRAP_START = 15.0    # angle of A's r_shoulder about B's neck axis, degrees from +x (B's right)


def arm_around_neck(sweep_deg: float = 320.0) -> tuple[np.ndarray, np.ndarray]:
    """A stands at B's right side facing B; A's right arm wraps round B's neck.

    B stands at the origin facing +y. A stands at (0.40, 0) facing -x. A's r_shoulder,
    r_elbow, r_wrist and r_hand_end lie on a helix of radius NECK_RADIUS about B's neck axis,
    from angle WRAP_START (B's right side) counter-clockwise seen from above (in front of B's
    throat, round its left side and behind it) through ``sweep_deg`` degrees, climbing
    WRAP_RISE over the height of B's neck segment.
    """
    b = standing()
    a = placed(standing(), 90.0, (0.40, 0.0, 0.0))
    arm = circle_points((0.0, 0.0, NECK_HEIGHT), NECK_RADIUS, WRAP_START, sweep_deg, 4, rise=WRAP_RISE)
    for name, p in zip(ARM["r"], arm):
        a[J[name]] = p
    return a, b


def arm_in_front_of_neck() -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`arm_around_neck`, but the arm passes in front of B's throat instead of
    round the neck: the shoulder stays where it is, the elbow is in front of the throat, the
    wrist and hand reach out past B's left side. Only r_elbow, r_wrist and r_hand_end move.
    """
    a, b = arm_around_neck()
    wrap = circle_points((0.0, 0.0, NECK_HEIGHT), NECK_RADIUS, WRAP_START, 320.0, 4, rise=WRAP_RISE)
    for name, (x, y), p in zip(ARM["r"][1:], ((0.05, 0.20), (-0.15, 0.24), (-0.30, 0.22)), wrap[1:]):
        a[J[name]] = (x, y, p[2])
    return a, b


def twisted_strands(half_turns: int, radius: float = 0.05, length: float = 2.0,
                    far: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Paths l_hand-r_hand of A and of B laid as a two-strand twist of ``half_turns`` half-turns.

    Both strands run up the vertical axis x = y = 0 from z = 0 to ``length``, on opposite sides
    of a helix of ``radius`` that turns ``half_turns * 180`` degrees in all; their 9 joints
    (HAND_TO_HAND) are evenly spaced in height. Every other joint of each body is laid out
    beyond its chest, at least ``far`` metres from the axis (see :func:`_attach_far`); A's
    rises as it goes out and B's falls, so no bone of A is collinear or coplanar with one of B.
    """
    out = []
    for phase, lift in ((0.0, 0.15), (180.0, -0.15)):
        p = standing()
        t = np.linspace(0.0, 1.0, len(HAND_TO_HAND))
        ang = np.radians(phase + 180.0 * half_turns * t)
        strand = np.stack([radius * np.cos(ang), radius * np.sin(ang), length * t], axis=1)
        for name, q in zip(HAND_TO_HAND, strand):
            p[J[name]] = q
        chest = p[J["chest"]]
        _attach_far(p, HAND_TO_HAND, (chest[0], chest[1], lift * np.hypot(chest[0], chest[1])), far)
        out.append(p)
    return out[0], out[1]


HUG_RADIUS = 0.20    # radius of A's arm loop about B's spine axis (m)
THORAX_HEIGHT = 1.25  # middle of B's thorax segment (spine 1.15 -> chest 1.35)
LUMBAR_HEIGHT = 1.07  # middle of B's lumbar segment (pelvis 1.00 -> spine 1.15)


def _attach_far(p: np.ndarray, keep: tuple[str, ...], out_dir, far: float) -> None:
    """Move every joint of ``p`` not in ``keep`` beyond its chest along ``out_dir``, at least
    ``far`` metres out: the standing body's layout laid down with its height axis along
    ``out_dir`` (not vertical) and its left-right axis horizontal (in place)."""
    chest = p[J["chest"]].copy()
    out_dir = np.asarray(out_dir, dtype=np.float64)
    out_dir = out_dir / np.linalg.norm(out_dir)
    side = np.cross((0.0, 0.0, 1.0), out_dir)
    side /= np.linalg.norm(side)
    up = np.cross(out_dir, side)
    base = standing()
    for name in body.JOINTS:
        if name not in keep:
            x, y, z = base[J[name]] - base[J["chest"]]
            p[J[name]] = chest + out_dir * (far + z) + side * x + up * y


def hug(height: float = THORAX_HEIGHT, left_deg: float = 230.0, right_deg: float = 100.0,
        far: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """A hugs B: A's path l_hand-r_hand is a horizontal loop round B's spine at ``height``.

    B stands at the origin facing +y in a T-pose (arms out of the way). A's chest is on a
    circle of HUG_RADIUS about B's spine axis, in front of B (angle 90 degrees from +x); A's
    left arm (l_shoulder .. l_hand_end) turns ``left_deg`` degrees clockwise from it, the right
    arm ``right_deg`` counter-clockwise, both on the circle, so the path l_hand-r_hand
    covers ``left_deg + right_deg`` degrees round B's torso. The rest of A leaves the chest
    horizontally forwards (+y), ``far`` metres out. Changing ``height`` translates the whole
    of A along B's spine.
    """
    b = t_pose()
    a = standing()
    angles = np.radians(90.0 + np.r_[-left_deg * np.arange(4, 0, -1) / 4, 0.0,
                                     right_deg * np.arange(1, 5) / 4])
    loop = np.stack([HUG_RADIUS * np.cos(angles), HUG_RADIUS * np.sin(angles),
                     np.full(9, height)], axis=1)
    for name, q in zip(HAND_TO_HAND, loop):
        a[J[name]] = q
    _attach_far(a, HAND_TO_HAND, (0.0, 1.0, 0.0), far)
    return a, b


def perturbed(posture: np.ndarray, rng: np.random.Generator, low: float, high: float) -> np.ndarray:
    """Every joint moved in a uniformly random direction by a distance uniform in [low, high] m."""
    direction = rng.normal(size=posture.shape)
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    return posture + direction * rng.uniform(low, high, size=posture.shape[:-1] + (1,))


def summed_joint_distance(x: tuple[np.ndarray, np.ndarray], y: tuple[np.ndarray, np.ndarray]) -> float:
    """Sum over both characters' 44 joints of the distance between scenes x and y (m)."""
    return float(sum(np.linalg.norm(p - q, axis=-1).sum() for p, q in zip(x, y)))


def mirror_posture(positions: np.ndarray) -> np.ndarray:
    """Reflect x -> -x and relabel left <-> right: the mirror image as a canonical posture (..., 22, 3)."""
    out = positions[..., body.MIRROR_JOINT, :].copy()
    out[..., 0] *= -1.0
    return out


SCENE_FAMILIES = ("neck", "front", "hug", "twist", "apart")


def random_scene(rng: np.random.Generator, family: str | None = None,
                 noise: tuple[float, float] = (0.005, 0.05)) -> tuple[np.ndarray, np.ndarray]:
    """A close-contact scene with random parameters and every joint of both bodies jittered.

    ``family`` (one of SCENE_FAMILIES, random when None) picks the scene; its parameters are
    drawn from ``rng`` (wrap angle, hug height and arm sweeps, number of half-turns, distance
    apart), then every joint moves by an isotropic normal step whose standard deviation is
    drawn uniformly from ``noise`` (metres). The floor of 5 mm keeps the scenes away from the
    exact symmetries and collinear bones of the hand-built layouts.
    """
    family = family or SCENE_FAMILIES[rng.integers(len(SCENE_FAMILIES))]
    if family == "neck":
        a, b = arm_around_neck(rng.uniform(200.0, 360.0))
    elif family == "front":
        a, b = arm_in_front_of_neck()
    elif family == "hug":
        a, b = hug(rng.uniform(1.02, 1.33), rng.uniform(120.0, 250.0), rng.uniform(60.0, 160.0))
    elif family == "twist":
        a, b = twisted_strands(int(rng.integers(1, 5)), rng.uniform(0.04, 0.12), rng.uniform(1.0, 2.0))
    else:
        a, b = apart(rng.uniform(0.3, 2.0))
    sigma = rng.uniform(*noise)
    return (a + rng.normal(scale=sigma, size=a.shape), b + rng.normal(scale=sigma, size=b.shape))
