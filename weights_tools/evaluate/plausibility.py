"""Plausibility: what a person watching an interaction sees (issue #32), per frame and per
sequence, the same rules for generated and ground-truth sequences.

    shape = synth_shape(objects.make("mug", 3))      # or mesh_shape(vertices, faces, top) for any mesh
    row = score(seq, shape, hands)                   # a synth.interactions.Sequence, hands posed by synth.hand
    row = score_posed(seq, shape, {side: (vertices [L, V, 3], joints [L, 21, 3])})
    row["signature"]["pour"]                         # does the object's path show the verb?
    table = summarize([row, ...])

physical.py's realism asks for a grip only while the object moves, so an object hanging
still in the air with no hand on it passes there; these rules look at every frame.

Inputs per sequence: the object's mesh in its own frame (vertices, triangles, the
articulated top part's vertices) with a signed distance to it, the per-frame object pose
(``seq.obj_rot``, ``seq.obj_t``, ``seq.angle``: points posed p' = R p + t, the top part
turned first about (0, 0, -1) by the angle) and, per present hand, its posed vertices and
21 joints (16 MANO joints, then the fingertips index, middle, pinky, ring, thumb). World:
metres, z up, the support (the table top) is z = 0; FPS frames a second. The signed
distance is synth.objects' exact one for the generator's objects (``synth_shape``) and
``MeshDistance`` for any other mesh (``mesh_shape``).

Per frame:

* lowest: z of the lowest posed object vertex.
* off support: lowest > SUPPORT_TOL (5 mm). Below support: lowest < -SUPPORT_TOL (the
  object sunk more than 5 mm into the table).
* near tips (per hand): fingertips with |signed distance| < GRIP_DIST (1.5 cm) to the
  object's surface, inside included.
* grip (per hand): the thumb tip and at least one other tip near, or at least MIN_TIPS (3)
  tips near. Gripped: some present hand grips.
* floating: off support and not gripped.
* penetration: the depth of the deepest hand vertex inside the object (0 when none), over
  the present hands (m; reported in mm).
* centre: the posed centre of the object's bounding box (its own frame, lid closed).
  Tilt: the angle between the object's up axis (the axis that is up when it rests on the
  table: ``rest_rotation``^T z for the generator's objects, z for placed meshes) posed,
  and world z.

Per sequence:

* floating share, below-support frames, grip share on the off-support frames, penetration
  mean over frames and max.
* max tilt (degrees); max turn (degrees): the rotation angle, about any axis, of each
  frame's orientation relative to the reference frame's (the first frame gripped or off
  support; frame 0 when there is none).
* lift (m): the highest rise of the centre above frame 0. Lid (rad): the largest opening
  of the top part beyond frame 0 (0 without a top part).
* reversals: the most reversals of the centre's velocity in a row, each within SHAKE_GAP
  (0.4 s) of the previous one. Over the frames where the centre moves faster than
  SHAKE_SPEED (0.1 m/s) only, a reversal is two consecutive such frames whose velocities
  point more than 90 degrees apart: along a straight back-and-forth it is a sign change of
  the velocity along that axis with the speed above SHAKE_SPEED before and after. (Along
  "the dominant axis" of the path, 6 % of the generator's shakes were missed: the lift
  before the shake is as fast and sets the axis. Without SHAKE_GAP, a pour's or a
  drink's out, tilt, untilt and back give 3 reversals at speed.)
* away (m): the largest distance the centre moved from frame 0 away from the body or up:
  |(max(dy, 0), max(dz, 0))| (the person sits at -y).
* drop (m): how far the lowest point came down from its highest to the last frame.
* held share: the share of the off-support frames gripped (1 when none is off support).
* changes hands (both hands present): on the first frame that exactly one hand grips,
  it is one hand; on the last such frame, the other; and between them a frame both grip.

Verb signatures (``VERB_RULES``; the thresholds are calibrated so that at least 95 % of
the generator's held-out sequences of each verb pass: evaluate_plausibility.py reports
the rates):

* pick_up: lift >= PICK_LIFT (5 cm) and held share >= HELD_SHARE (0.9).
* put_down: the last frame on the support (|lowest| <= SUPPORT_TOL) and either the first
  frame off support or drop >= PUT_DOWN_DROP (5 cm).
* pass: changes hands.
* pour: max tilt >= POUR_TILT (60 degrees).
* shake: reversals >= SHAKE_REVERSALS (3).
* inspect: max turn >= INSPECT_TURN (30 degrees).
* drink: lift >= DRINK_LIFT (8 cm) and max tilt >= DRINK_TILT (30 degrees).
* open: an articulated object whose lid opens >= OPEN_ANGLE (0.5 rad).
* hand_over: away >= HAND_OVER_AWAY (15 cm).

Calibration: on the 1000 held-out sequences of ``generate_dataset.py --seed 0 --count 10000``
every verb's sequences pass their signature (100 %), with the least value of each verb's
measure: pick_up lift 10.2 cm, held share 1; put_down first lowest point 12.2 cm, last
0 mm; pour tilt 86.7 degrees; shake 3 reversals; inspect turn 34.7 degrees; drink lift
22.1 cm, tilt 40.4 degrees; open 1.20 rad; hand_over away 27.4 cm; every pass changes
hands. No ground-truth frame floats or is below the support; every off-support frame is
gripped; penetration 0.04 mm mean.

Multimodality (``path_distances``): two sequences resampled to MM_SAMPLES frames over
their lengths (linear interpolation): the mean distance between their object centres, and
between their wrists (mean over the hands both have).
"""

import dataclasses
import types

import numpy as np

from evaluate import physical
from synth import objects

__all__ = ["FPS", "SUPPORT_TOL", "GRIP_DIST", "MIN_TIPS", "THUMB", "TIPS", "HELD_SHARE", "PICK_LIFT",
           "PUT_DOWN_DROP", "POUR_TILT", "SHAKE_REVERSALS", "SHAKE_SPEED", "SHAKE_GAP", "INSPECT_TURN", "DRINK_LIFT",
           "DRINK_TILT", "OPEN_ANGLE", "HAND_OVER_AWAY", "MM_SAMPLES", "VERB_RULES", "Shape", "MeshDistance",
           "synth_shape", "mesh_shape", "score", "score_posed", "path_distances", "summarize"]

FPS = 30
SUPPORT_TOL = 0.005    # m: off support above it, below support under -SUPPORT_TOL
GRIP_DIST = 0.015      # m: a fingertip this close to the surface (or inside) is near
MIN_TIPS = 3           # near fingertips that grip without the thumb
THUMB = 4              # the thumb among the 5 tips (joints 16..20: index, middle, pinky, ring, thumb)
TIPS = slice(16, 21)
HELD_SHARE = 0.9       # pick_up: share of the off-support frames gripped
PICK_LIFT = 0.05       # m
PUT_DOWN_DROP = 0.05   # m
POUR_TILT = 60.0       # degrees
SHAKE_REVERSALS = 3
SHAKE_SPEED = 0.1      # m/s: a reversal has this speed before and after it
SHAKE_GAP = 0.4        # s: at most this between the reversals of a shake
INSPECT_TURN = 30.0    # degrees
DRINK_LIFT = 0.08      # m
DRINK_TILT = 30.0      # degrees
OPEN_ANGLE = 0.5       # rad
HAND_OVER_AWAY = 0.15  # m
MM_SAMPLES = 64

VERB_RULES = {
    "pick_up": lambda s: s["lift_m"] >= PICK_LIFT and s["held_share"] >= HELD_SHARE,
    "put_down": lambda s: abs(s["lowest_last_m"]) <= SUPPORT_TOL and (s["lowest_first_m"] > SUPPORT_TOL
                                                                      or s["drop_m"] >= PUT_DOWN_DROP),
    "pass": lambda s: s["changes_hands"],
    "pour": lambda s: s["tilt_deg"] >= POUR_TILT,
    "shake": lambda s: s["reversals"] >= SHAKE_REVERSALS,
    "inspect": lambda s: s["turn_deg"] >= INSPECT_TURN,
    "drink": lambda s: s["lift_m"] >= DRINK_LIFT and s["tilt_deg"] >= DRINK_TILT,
    "open": lambda s: s["articulated"] and s["lid_rad"] >= OPEN_ANGLE,
    "hand_over": lambda s: s["away_m"] >= HAND_OVER_AWAY,
}
_Z = np.array([0.0, 0.0, 1.0])


@dataclasses.dataclass
class Shape:
    """An object as the rules read it (its own frame)."""
    vertices: np.ndarray   # [V, 3] m
    top: np.ndarray        # [V] bool: the articulated top part (all False for a rigid object)
    up: np.ndarray         # [3] the axis that is up when the object rests on the table
    sdf: object            # (points [M, 3], angle, cutoff) -> [M] signed distance (< 0 inside), exact below cutoff

    @property
    def articulated(self):
        return bool(self.top.any())


def synth_shape(obj):
    """A synth.objects.ObjectModel (its exact signed distance)."""
    return Shape(obj.vertices, obj.part == 1, obj.rest_rotation.T @ _Z, obj.sdf)


def mesh_shape(vertices, faces, top=None):
    """Any triangle mesh, placed z up (``MeshDistance``; ``top``: per-vertex top-part labels)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    top = np.zeros(len(vertices), bool) if top is None else np.asarray(top, dtype=bool)
    return Shape(vertices, top, _Z, MeshDistance(vertices, faces, top))


class MeshDistance:
    """Signed distance to a triangle mesh: the distance to the nearest triangle, signed by
    the angle-weighted pseudo-normal of its nearest feature (face, edge or vertex;
    Baerentzen and Aanaes 2005), exact for a closed, consistently wound mesh. Numpy only:
    each query point is compared with the triangles whose bounding sphere is within a
    radius (the cutoff, doubled until the nearest triangle is within it); points farther
    than ``cutoff`` from the mesh's bounding box get that box distance (a lower bound)."""

    PAIRS = 1 << 20  # query x triangle pairs per block

    def __init__(self, vertices, faces, top=None):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.top = np.zeros(len(self.vertices), bool) if top is None else np.asarray(top, dtype=bool)
        self.origin = (self.vertices.min(0) + self.vertices.max(0)) / 2  # computed about it (fewer rounding errors)
        if not len(self.faces):
            raise ValueError("MeshDistance: a mesh without triangles")
        self._posed = {}

    def _tables(self, angle):
        """Per-triangle corners, pseudo-normals and bounding spheres of the mesh at ``angle``."""
        if angle not in self._posed:
            if len(self._posed) > 8:
                self._posed.clear()
            v = self.vertices - self.origin
            if angle != 0.0 and self.top.any():
                v = v.copy()
                v[self.top] = (self.vertices[self.top] @ objects.rotation_about_minus_z(angle).T) - self.origin
            corner = v[self.faces]                                          # [F, 3, 3]
            n = np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0])
            area = np.linalg.norm(n, axis=1)
            keep = area > 1e-12 * max(np.abs(v).max(), 1e-9) ** 2        # degenerate triangles have no surface
            faces, corner, n = self.faces[keep], corner[keep], n[keep] / area[keep, None]
            vertex_n = np.zeros_like(v)
            for k in range(3):
                e1, e2 = corner[:, (k + 1) % 3] - corner[:, k], corner[:, (k + 2) % 3] - corner[:, k]
                lengths = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
                cos = np.einsum("ij,ij->i", e1, e2) / np.maximum(lengths, 1e-300)
                np.add.at(vertex_n, faces[:, k], np.arccos(np.clip(cos, -1, 1))[:, None] * n)
            edges = np.sort(np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], 1), -1).reshape(-1, 2)
            _, inverse = np.unique(edges, axis=0, return_inverse=True)
            edge_n = np.zeros((inverse.max() + 1, 3))
            np.add.at(edge_n, inverse.reshape(-1), np.repeat(n, 3, 0))
            centre = corner.mean(1)
            self._posed[angle] = dict(
                corner=corner, face_n=n, vertex_n=vertex_n[faces], edge_n=edge_n[inverse.reshape(-1)].reshape(-1, 3, 3),
                centre=centre, radius=np.linalg.norm(corner - centre[:, None], axis=2).max(1),
                lo=v.min(0), hi=v.max(0))
        return self._posed[angle]

    def __call__(self, points, angle=0.0, cutoff=None):
        t = self._tables(float(angle))
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.origin
        box = np.linalg.norm(np.maximum(np.maximum(t["lo"] - p, p - t["hi"]), 0.0), axis=1)
        out = box.copy()
        todo = np.flatnonzero(box < cutoff) if cutoff is not None else np.arange(len(p))
        radius = cutoff if cutoff is not None else max(float(np.linalg.norm(t["hi"] - t["lo"])) / 32, 1e-9)
        cc = (t["centre"] ** 2).sum(1)
        block = max(1, self.PAIRS // len(cc))
        while len(todo):
            found = np.zeros(len(todo), bool)
            for s in range(0, len(todo), block):
                q = p[todo[s:s + block]]
                d2 = (q ** 2).sum(1)[:, None] + cc[None] - 2 * q @ t["centre"].T
                gap = np.sqrt(np.maximum(d2, 0.0)) - t["radius"]  # a lower bound of each triangle's distance
                qi, ti = np.nonzero(gap < radius * (1 + 1e-9))
                if not len(qi):
                    continue
                dist, sign = _pair_distance(q[qi], t, ti)
                order = np.lexsort((dist, qi))
                first = order[np.unique(qi[order], return_index=True)[1]]
                ok = dist[first] <= radius
                hit = todo[s + qi[first[ok]]]
                out[hit] = sign[first[ok]] * dist[first[ok]]
                found[s + qi[first[ok]]] = True
            todo, radius = todo[~found], 2 * radius
        return out


def _pair_distance(q, t, ti):
    """(distance, sign) of points q [P, 3] to triangles ti [P] (closest point as in Ericson,
    Real-Time Collision Detection 5.1.5; the sign from the nearest feature's pseudo-normal)."""
    a, b, c = (t["corner"][ti, k] for k in range(3))
    ab, ac, ap, bp, cp = b - a, c - a, q - a, q - b, q - c
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        closest = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]
        normal = t["face_n"][ti]
        # The regions in reverse order of Ericson's tests, so that the first test that holds wins.
        regions = [
            ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
             lambda: b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[:, None], t["edge_n"][ti, 1]),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), lambda: a + ac * (d2 / (d2 - d6))[:, None], t["edge_n"][ti, 2]),
            ((d6 >= 0) & (d5 <= d6), lambda: c, t["vertex_n"][ti, 2]),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), lambda: a + ab * (d1 / (d1 - d3))[:, None], t["edge_n"][ti, 0]),
            ((d3 >= 0) & (d4 <= d3), lambda: b, t["vertex_n"][ti, 1]),
            ((d1 <= 0) & (d2 <= 0), lambda: a, t["vertex_n"][ti, 0]),
        ]
        for where, point, pseudo in regions:
            closest = np.where(where[:, None], point(), closest)
            normal = np.where(where[:, None], pseudo, normal)
    offset = q - closest
    return np.linalg.norm(offset, axis=1), np.where(dot(offset, normal) < 0, -1.0, 1.0)


def _surface_distance(shape, seq, points, angle):
    """[L, N] signed distance of world points [L, N, 3] to the object in each frame."""
    local = np.einsum("lji,lnj->lni", seq.obj_rot, points - seq.obj_t[:, None])  # R^T (p - t)
    out = np.empty(points.shape[:2])
    for a in np.unique(angle):
        sel = angle == a
        out[sel] = shape.sdf(local[sel].reshape(-1, 3), float(a), cutoff=GRIP_DIST).reshape(int(sel.sum()), -1)
    return out


def _rotation_angle(r):
    """Degrees of rotations [..., 3, 3]."""
    return np.degrees(np.arccos(np.clip((np.trace(r, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)))


def _reversals(centre, fps):
    """The most reversals of the centre's velocity in a row (module docstring)."""
    v = np.gradient(centre, axis=0) * fps if len(centre) > 1 else np.zeros((len(centre), 3))
    fast = np.flatnonzero(np.linalg.norm(v, axis=1) > SHAKE_SPEED)
    at = fast[1:][np.einsum("ij,ij->i", v[fast[1:]], v[fast[:-1]]) < 0]  # the frame after each reversal
    if not len(at):
        return 0
    breaks = np.flatnonzero(np.diff(at) > SHAKE_GAP * fps)
    return int(np.diff(np.concatenate([[-1], breaks, [len(at) - 1]])).max())


def _changes_hands(grip):
    """Both hands: the first solo-gripped frame's hand is not the last one's, with a frame
    both grip between them."""
    if len(grip) < 2:
        return False
    left, right = grip["left"], grip["right"]
    solo = np.flatnonzero(left ^ right)
    if not len(solo) or left[solo[0]] == left[solo[-1]]:
        return False
    return bool((left & right)[solo[0]:solo[-1]].any())


def score_posed(seq, shape, posed, fps=FPS):
    """The per-frame arrays and per-sequence values (module docstring) of one sequence:
    ``seq`` gives the object pose (obj_rot, obj_t, angle, length), ``posed`` the present
    hands {side: (vertices [L, V, 3], joints [L, 21, 3])}."""
    length = seq.length
    angle = np.asarray(seq.angle, dtype=np.float64) if shape.articulated else np.zeros(length)
    pose = types.SimpleNamespace(length=length, angle=angle, obj_rot=seq.obj_rot, obj_t=seq.obj_t)
    lowest = physical.posed_points(pose, shape.vertices, shape.top)[..., 2].min(1)
    off, below = lowest > SUPPORT_TOL, lowest < -SUPPORT_TOL
    depth = np.zeros(length)
    grip = {}
    for side, (verts, joints) in posed.items():
        d = _surface_distance(shape, pose, np.concatenate([verts, joints[:, TIPS]], 1), angle)
        depth = np.maximum(depth, np.maximum(-d[:, :-5], 0).max(1))
        near = np.abs(d[:, -5:]) < GRIP_DIST
        grip[side] = (near[:, THUMB] & (near.sum(1) >= 2)) | (near.sum(1) >= MIN_TIPS)
    gripped = np.any(list(grip.values()), 0) if grip else np.zeros(length, bool)
    centre = np.einsum("lij,j->li", seq.obj_rot, (shape.vertices.min(0) + shape.vertices.max(0)) / 2) + seq.obj_t
    tilt = np.degrees(np.arccos(np.clip(np.einsum("lij,j->li", seq.obj_rot, shape.up)[:, 2], -1.0, 1.0)))
    held = np.flatnonzero(gripped | off)
    ref = held[0] if len(held) else 0
    turn = _rotation_angle(np.einsum("ji,ljk->lik", seq.obj_rot[ref], seq.obj_rot))
    rise = centre - centre[0]
    row = {
        "frames": {"lowest": lowest, "off_support": off, "below_support": below, "gripped": gripped,
                   "floating": off & ~gripped, "penetration": depth},
        "length": length, "articulated": shape.articulated,
        "lowest_first_m": float(lowest[0]), "lowest_last_m": float(lowest[-1]),
        "grip": grip, "centre": centre,
        "wrist": {side: joints[:, 0] for side, (_, joints) in posed.items()},
        "tilt_deg": float(tilt.max()), "turn_deg": float(turn[ref:].max()), "lift_m": float(rise[:, 2].max()),
        "lid_rad": float((angle - angle[0]).max()), "reversals": _reversals(centre, fps),
        "away_m": float(np.hypot(np.maximum(rise[:, 1], 0), np.maximum(rise[:, 2], 0)).max()),
        "drop_m": float(lowest.max() - lowest[-1]),
        "held_share": float(gripped[off].mean()) if off.any() else 1.0,
        "changes_hands": _changes_hands(grip),
    }
    row["signature"] = {verb: bool(rule(row)) for verb, rule in VERB_RULES.items()}
    return row


def score(seq, shape, hands, fps=FPS):
    """``score_posed`` of a synth.interactions.Sequence, its hands posed with ``hands`` (synth.hand)."""
    posed = {side: hands[side].forward(seq.rot[side], seq.wrist[side]) for side in seq.rot}
    return score_posed(seq, shape, posed, fps)


def _resample(x, n):
    """x [L, ...] at n evenly spaced times over its length (linear interpolation)."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 1:
        return np.repeat(x, n, 0)
    t = np.linspace(0, len(x) - 1, n)
    i = np.minimum(np.floor(t).astype(np.int64), len(x) - 2)
    w = (t - i).reshape((-1,) + (1,) * (x.ndim - 1))
    return (1 - w) * x[i] + w * x[i + 1]


def path_distances(a, b):
    """(object centre distance, wrist distance or nan) of two scored sequences (m)."""
    def gap(x, y):
        return float(np.linalg.norm(_resample(x, MM_SAMPLES) - _resample(y, MM_SAMPLES), axis=1).mean())
    d_obj = gap(a["centre"], b["centre"])
    d_wrist = [gap(a["wrist"][s], b["wrist"][s]) for s in sorted(set(a["wrist"]) & set(b["wrist"]))]
    return d_obj, float(np.mean(d_wrist)) if d_wrist else float("nan")


def _mean(x):
    x = np.asarray(x, dtype=np.float64)
    return float(x.mean()) if x.size else float("nan")


def summarize(rows, verbs=None):
    """One table column from scored sequences: frame-pooled shares, per-sequence means,
    and per verb the share of ``verbs[i]``'s signature passed (``verbs``: each row's verb)."""
    cat = {k: np.concatenate([r["frames"][k] for r in rows]) for k in rows[0]["frames"]}
    off = cat["off_support"]
    out = {"sequences": len(rows), "frames": int(len(off)),
           "floating_share": _mean(cat["floating"]), "below_frames": int(cat["below_support"].sum()),
           "below_share": _mean(cat["below_support"]), "off_support_share": _mean(off),
           "grip_off_support_share": _mean(cat["gripped"][off]),
           "penetration_mean_mm": _mean(cat["penetration"]) * 1e3,
           "penetration_max_mm": _mean([r["frames"]["penetration"].max() for r in rows]) * 1e3,
           "penetration_worst_mm": float(cat["penetration"].max()) * 1e3,
           "tilt_max_deg": _mean([r["tilt_deg"] for r in rows]), "turn_max_deg": _mean([r["turn_deg"] for r in rows]),
           "tilt_largest_deg": max(r["tilt_deg"] for r in rows), "turn_largest_deg": max(r["turn_deg"] for r in rows)}
    if verbs is not None:
        by_verb = {}
        for r, v in zip(rows, verbs):
            by_verb.setdefault(v, []).append(r["signature"][v])
        out["signature"] = {v: {"passed": int(sum(p)), "of": len(p), "share": _mean(p)} for v, p in by_verb.items()}
    return out
