"""Physical metrics of one interaction, per frame, from the object's exact signed distance.

    frames = sequence_frames(seq, objects.make(category, size), hands, points, top)
    row = summarize([frames, ...])

Definitions (``seq``: a ``synth.interactions.Sequence``; the object's ``sdf`` is exact,
negative inside; at the model's frame rate, 30 frames a second):

* penetration: per frame the depth of the deepest hand vertex inside the object, 0 when
  none is (both hands; mm). Mean = over all frames; max = each sequence's worst frame,
  averaged over sequences.
* intersection volume: per frame the volume of the hand meshes inside the object (cm3):
  voxel centres on a VOXEL grid over the hand's box that lie inside the closed hand mesh
  (parity of ray crossings along +z) and inside the object (sdf < 0), times VOXEL^3; frames
  in which no hand vertex is inside count 0.
* must hold: the object moves, its fastest point (of its 1024 points, the lid's turned
  by the lid angle) faster than HOLD_SPEED. An object cannot move by itself; in the
  generated data it moves only while held (and no free frame of the held-out split is
  this fast), so the rule needs no phase labels and reads generated motion the same way.
* contact: a frame is in contact when some present hand has >= 3 fingertips within TOUCH
  (5 mm, inside included) of the surface; the contact ratio counts must-hold frames only.
* realistic: penetration < 5 mm and, on a must-hold frame, in contact. Realism = the
  share of realistic frames.
* where realism is lost (``summarize``'s "lost", shares of all frames, summing to
  1 - realism): "deep" frames (penetration >= 5 mm), then the other unrealistic frames (must
  hold, no contact) by the gap of the nearest hand vertex to the surface: "inside" (< 0),
  "touching" (< TOUCH), "near" (< NEAR_GAP), "far"; and "slow": must-hold frames whose
  object moves slower than SLOW_HOLD (a creeping object rather than a carried one).
* jerk: third finite difference of positions times fps^3, |d3x/dt3| in m/s3, averaged over
  the 21 joints of each present hand (hand jerk) or the object's 1024 points (object jerk).
"""

import numpy as np

from synth import grasp, objects, quality

__all__ = ["VOXEL", "HOLD_SPEED", "MAX_DEPTH", "MIN_TIPS", "posed_points", "must_hold", "jerk", "mesh_interior",
           "object_speed", "intersection_volume", "frame_realism", "sequence_frames", "realism_lost",
           "summarize"]

VOXEL = 0.002       # m, the intersection volume's grid
HOLD_SPEED = 0.03   # m/s, an object point faster than this needs a holding hand
MAX_DEPTH = 0.005   # m, deeper penetration makes a frame unrealistic
MIN_TIPS = 3        # fingertips within grasp.TOUCH that make a hold
NEAR_GAP = 0.01     # m, "near" in the realism-lost breakdown (hand_object_sdf is exact within 1 cm)
SLOW_HOLD = 2 * HOLD_SPEED  # m/s, "slow" there


def posed_points(seq, points, top):
    """World positions [L, N, 3] of object-frame points (``top``: lid points, turned first)."""
    p = np.broadcast_to(np.asarray(points, dtype=np.float64), (seq.length,) + np.shape(points)).copy()
    top = np.asarray(top, dtype=bool)
    if top.any():
        lid = np.stack([objects.rotation_about_minus_z(float(a)) for a in seq.angle])
        p[:, top] = np.einsum("lij,lnj->lni", lid, p[:, top])
    return np.einsum("lij,lnj->lni", seq.obj_rot, p) + seq.obj_t[:, None]


def object_speed(posed, fps):
    """[L] speed (m/s) of the fastest object point, by central differences (0 for one frame)."""
    if len(posed) < 2:
        return np.zeros(len(posed))
    return np.linalg.norm(np.gradient(posed, axis=0), axis=-1).max(-1) * fps


def must_hold(speed):
    """[L] bool of object_speed's [L]: the fastest object point moves faster than HOLD_SPEED."""
    return speed > HOLD_SPEED


def jerk(positions, fps):
    """|third finite difference| * fps^3 [L - 3] of positions [L, K, 3], averaged over the K points."""
    return np.linalg.norm(np.diff(positions, 3, axis=0), axis=-1).mean(-1) * fps ** 3


def mesh_interior(vertices, faces, lo, spacing, shape):
    """[nx, ny, nz] bool: the voxel centres lo + spacing * (i, j, k) inside the closed mesh,
    by the parity of the mesh's crossings of the ray from each centre towards +z."""
    nx, ny, nz = shape
    g = (np.asarray(vertices, dtype=np.float64)[faces] - lo) / spacing  # [F, 3 corners, 3] grid units
    i0 = np.clip(np.ceil(g[..., 0].min(1)), 0, nx).astype(np.int64)
    i1 = np.clip(np.floor(g[..., 0].max(1)), -1, nx - 1).astype(np.int64)
    j0 = np.clip(np.ceil(g[..., 1].min(1)), 0, ny).astype(np.int64)
    j1 = np.clip(np.floor(g[..., 1].max(1)), -1, ny - 1).astype(np.int64)
    ni, nj = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
    count = ni * nj  # columns under each triangle's box
    t = np.repeat(np.arange(len(faces)), count)
    o = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    i, j = i0[t] + o // nj[t], j0[t] + o % nj[t]
    a, b, c = g[t, 0], g[t, 1], g[t, 2]
    d = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        wb = ((i - a[:, 0]) * (c[:, 1] - a[:, 1]) - (j - a[:, 1]) * (c[:, 0] - a[:, 0])) / d
        wc = ((b[:, 0] - a[:, 0]) * (j - a[:, 1]) - (b[:, 1] - a[:, 1]) * (i - a[:, 0])) / d
        wa = 1 - wb - wc
        z = wa * a[:, 2] + wb * b[:, 2] + wc * c[:, 2]
    hit = (d != 0) & (wa >= 0) & (wb >= 0) & (wc >= 0)
    above = np.clip(np.ceil(z[hit]), 0, nz).astype(np.int64)  # the crossing is above voxels k < above
    crossings = np.zeros((nx, ny, nz + 1), dtype=np.int64)
    np.add.at(crossings, (i[hit], j[hit], above), 1)
    over = np.cumsum(crossings[..., ::-1], -1)[..., ::-1]  # over[..., k] = crossings with above >= k
    return over[..., 1:] % 2 == 1


def intersection_volume(vertices, faces, obj, rot, t, angle, spacing=VOXEL):
    """Volume (m3) of the closed mesh (world vertices) inside the object posed by (rot, t, angle)."""
    box = obj.posed_vertices(angle) @ rot.T + t
    lo = np.maximum(vertices.min(0), box.min(0) - spacing)
    hi = np.minimum(vertices.max(0), box.max(0) + spacing)
    if (hi < lo).any():
        return 0.0
    shape = (np.floor((hi - lo) / spacing) + 1).astype(np.int64)
    cells = np.argwhere(mesh_interior(vertices, faces, lo, spacing, shape))
    if not len(cells):
        return 0.0
    local = (lo + spacing * cells - t) @ rot  # world -> object frame: R^T (p - t)
    return float((obj.sdf(local, angle, cutoff=spacing) < 0).sum()) * spacing ** 3


def frame_realism(depth, tips, hold):
    """[L] bool: realistic frames from penetration depth (m), fingertips in touch and must-hold flags."""
    return (np.asarray(depth) < MAX_DEPTH) & ((np.asarray(tips) >= MIN_TIPS) | ~np.asarray(hold, dtype=bool))


def sequence_frames(seq, obj, hands, points, top, fps=30, spacing=VOXEL):
    """Per-frame arrays of one sequence (module docstring): penetration (m), volume (m3),
    tips (most fingertips of one hand in touch), must_hold, realistic, and the jerk
    samples [L - 3] of the hands (mean over present hands) and of the object; gap (m, signed
    distance of the nearest hand vertex to the surface) and object_speed (m/s) for the
    realism-lost breakdown."""
    length = seq.length
    depth = np.zeros(length)
    gap = np.full(length, np.inf)
    volume = np.zeros(length)
    tips = np.zeros(length, dtype=np.int64)
    hand_jerk = []
    for side in seq.rot:
        sdf = quality.hand_object_sdf(seq, obj, hands, side)
        depth = np.maximum(depth, np.maximum(-sdf, 0).max(1))
        nearest = sdf.min(1)
        gap = np.minimum(gap, nearest)
        tips = np.maximum(tips, (sdf[:, hands[side].tips] < grasp.TOUCH).sum(1))
        verts, joints = hands[side].forward(seq.rot[side], seq.wrist[side])
        for f in np.flatnonzero(nearest < 0):
            volume[f] += intersection_volume(verts[f], hands[side].faces, obj, seq.obj_rot[f], seq.obj_t[f],
                                             float(seq.angle[f]), spacing)
        hand_jerk.append(jerk(joints, fps))
    posed = posed_points(seq, points, top)
    speed = object_speed(posed, fps)
    hold = must_hold(speed)
    return {"penetration": depth, "volume": volume, "tips": tips, "must_hold": hold, "contact": tips >= MIN_TIPS,
            "realistic": frame_realism(depth, tips, hold), "hand_jerk": np.mean(hand_jerk, 0),
            "object_jerk": jerk(posed, fps), "gap": gap, "object_speed": speed}


def _mean(x):
    return float(x.mean()) if len(x) else float("nan")


def realism_lost(cat):
    """The realism-lost breakdown (module docstring) of frame-pooled ``sequence_frames`` arrays."""
    deep = cat["penetration"] >= MAX_DEPTH
    gap, ungripped = cat["gap"], ~cat["realistic"] & ~deep
    bins = {"inside": gap < 0, "touching": (gap >= 0) & (gap < grasp.TOUCH),
            "near": (gap >= grasp.TOUCH) & (gap < NEAR_GAP), "far": gap >= NEAR_GAP}
    lost = {"deep": deep} | {k: ungripped & b for k, b in bins.items()}
    lost["slow"] = cat["must_hold"] & (cat["object_speed"] < SLOW_HOLD)
    return {k: _mean(v) for k, v in lost.items()}


def summarize(frames):
    """One table row from ``sequence_frames`` of several sequences (frame-pooled means)."""
    cat = {k: np.concatenate([f[k] for f in frames]) for k in frames[0]}
    hold = cat["must_hold"]
    return {"sequences": len(frames), "frames": int(len(cat["penetration"])),
            "penetration_mean_mm": _mean(cat["penetration"]) * 1e3,
            "penetration_max_mm": _mean(np.array([f["penetration"].max() for f in frames])) * 1e3,
            "volume_cm3": _mean(cat["volume"]) * 1e6,
            "must_hold_share": _mean(hold), "contact_ratio": _mean(cat["contact"][hold]),
            "hand_jerk": _mean(cat["hand_jerk"]), "object_jerk": _mean(cat["object_jerk"]),
            "realism": _mean(cat["realistic"]), "lost": realism_lost(cat)}
