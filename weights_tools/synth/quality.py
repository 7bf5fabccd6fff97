"""Checks of generated interactions (used by the tests) and a statistics CLI.

    /usr/bin/python3 -m synth.quality --count 200 --seed 0      # from weights_tools/
    /usr/bin/python3 -m synth.quality --blur DIR/train.npz      # a stored split's mean blur

Per sequence: the signed distance of every hand vertex to the object in every frame
(penetration = negative), the fingertips on the object while holding, how rigidly the
object follows a holding hand, the table clearance, the contact-map size. Per stored
split: the mean blur (``mean_blur``).
"""

import argparse
import collections
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from synth import dataset, grasp, hand as handlib, interactions, objects  # noqa: E402

__all__ = ["hand_object_sdf", "attachment_drift", "table_clearance", "sequence_stats", "mean_blur"]


def _to_object(seq, points, f):
    """World points of frame f -> the object frame (lid angle applied by the caller's sdf)."""
    return (points - seq.obj_t[f]) @ seq.obj_rot[f]


def hand_object_sdf(seq, obj, hands, side, frames=None, vertices=None):
    """Signed distance [len(frames), n] of the hand's vertices to the object."""
    frames = np.arange(seq.length) if frames is None else np.asarray(frames)
    verts, _ = hands[side].forward(seq.rot[side][frames], seq.wrist[side][frames], vertices, with_joints=False)
    out = np.empty(verts.shape[:2])
    for k, f in enumerate(frames):
        out[k] = obj.sdf(_to_object(seq, verts[k], f), float(seq.angle[f]), cutoff=0.01)
    return out


def attachment_drift(seq, side):
    """Largest change (m, rad) of the hand's pose relative to the object (or its lid)
    within each stretch of frames where the hand holds: 0 for a rigid carry."""
    hold = seq.holding[side]
    worst_t, worst_r = 0.0, 0.0
    lid = interactions._lid
    start = None
    for f in range(seq.length + 1):
        if f < seq.length and hold[f]:
            if start is None:
                start = f
            continue
        if start is not None:
            rel = []
            for g in range(start, f):
                r_o = seq.obj_rot[g]
                g_held = seq.grasps[side]
                part = any(gr.part == 1 for gr in g_held)
                if part:
                    r_o = r_o @ lid(float(seq.angle[g]))
                rel.append((r_o.T @ seq.rot[side][g][0], r_o.T @ (seq.wrist[side][g] - seq.obj_t[g])))
            r0, t0 = rel[0]
            for r, t in rel[1:]:
                worst_t = max(worst_t, float(np.linalg.norm(t - t0)))
                worst_r = max(worst_r, float(np.linalg.norm(handlib.rotmat_to_axis_angle(r0.T @ r))))
            start = None
    return worst_t, worst_r


def table_clearance(seq, hands, side):
    """Lowest hand vertex over the sequence (m above the table plane z = 0)."""
    verts, _ = hands[side].forward(seq.rot[side], seq.wrist[side], with_joints=False)
    return float(verts[..., 2].min())


def sequence_stats(seq, obj, hands, contact):
    """Numbers for one sequence (see the module docstring)."""
    lowest = min(float((obj.posed_vertices(float(seq.angle[f])) @ seq.obj_rot[f].T + seq.obj_t[f])[:, 2].min())
                 for f in range(seq.length))
    out = {"verb": seq.verb, "hand_type": seq.hand_type, "category": seq.category, "length": seq.length,
           "contact_points": int(sum(c.sum() for c in contact.values())), "object_lowest": lowest}
    for side in seq.rot:
        d = hand_object_sdf(seq, obj, hands, side)
        hold = seq.holding[side]
        tips = d[:, hands[side].tips]
        out[side] = {
            "min_sdf_all": float(d.min()),
            "min_sdf_holding": float(d[hold].min()) if hold.any() else None,
            "tips_on_min": int((tips[hold] < grasp.TOUCH).sum(1).min()) if hold.any() else None,
            "holding_frames": int(hold.sum()),
            "drift": attachment_drift(seq, side),
            "table": table_clearance(seq, hands, side),
        }
    return out


def mean_blur(data):
    """What a network that predicts the mean of what its condition does not decide would
    miss by: per (category, verb, hand type, first hand, hand) group of a loaded split
    (``dataset.load``), the rms distance (m) of each holding frame's hand-minus-object
    translation to the group's mean at the same frame index. {group: (rms, sequences)}."""
    a, groups = data.a, collections.defaultdict(list)
    for i in range(len(data)):
        obj = data.frames(i, "x_obj")[:, :3]
        for side in ("lhand", "rhand"):
            x = data.frames(i, "x_" + side)
            if x is None:
                continue
            key = tuple(str(a[k][i]) for k in ("category", "verb", "hand_type", "first_hand")) + (side,)
            groups[key].append((x[:, :3] - obj, data.holding(i, side)))
    out = {}
    for key, items in groups.items():
        longest = max(len(off) for off, _ in items)
        total, count = np.zeros((longest, 3)), np.zeros(longest)
        for off, _ in items:
            total[:len(off)] += off
            count[:len(off)] += 1
        mean = total / count[:, None]
        sq = np.concatenate([((off - mean[:len(off)])[hold] ** 2).sum(1) for off, hold in items])
        if len(sq):
            out[key] = (float(np.sqrt(sq.mean())), len(items))
    return out


def _blur_summary(path):
    """The CLI's summary over the groups of 5 or more sequences, in cm."""
    blur = mean_blur(dataset.load(path))
    kept = {key: rms * 100 for key, (rms, n) in blur.items() if n >= 5}
    cm = np.array(list(kept.values()))
    per_verb = {verb: [] for _, verb, *_ in blur}  # a verb without such groups: nan
    for (_, verb, *_), rms in kept.items():
        per_verb[verb].append(rms)
    return {"groups": len(blur), "groups_with_5_or_more": len(kept),
            "cm_over_those": {"median": round(float(np.median(cm)), 2), "p25": round(float(np.percentile(cm, 25)), 2),
                              "p75": round(float(np.percentile(cm, 75)), 2)},
            "cm_per_verb_median": {v: round(float(np.median(g or [np.nan])), 2) for v, g in sorted(per_verb.items())}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", default="train")
    ap.add_argument("--cache", default="/tmp/t2h_synth/grasps")
    ap.add_argument("--blur", metavar="NPZ", help="print the mean blur of this stored split instead")
    args = ap.parse_args(argv)
    if args.blur:
        print(json.dumps(_blur_summary(args.blur), indent=1))
        return 0
    import torch
    torch.set_num_threads(1)
    from synth import generate_dataset
    lib = generate_dataset.make_library(handlib.default_hand_path(), args.cache)
    rows, t_gen = [], 0.0
    for i in range(args.count):
        spec = dataset.plan(args.seed, args.split, i)
        t = time.time()
        seq, contact = dataset.generate_one(lib, spec)
        t_gen += time.time() - t
        rows.append(sequence_stats(seq, objects.make(spec["category"], spec["size"]), lib.hands, contact))
    per_hand = [r[s] for r in rows for s in ("right", "left") if s in r]
    hold = [h for h in per_hand if h["holding_frames"]]
    pen_hold = np.array([h["min_sdf_holding"] for h in hold])
    pen_all = np.array([h["min_sdf_all"] for h in per_hand])
    summary = {
        "sequences": len(rows), "ms_per_sequence": round(t_gen / len(rows) * 1e3, 1),
        "penetration_holding_mm": {"worst": round(-pen_hold.min() * 1e3, 2),
                                   "p99": round(-np.percentile(pen_hold, 1) * 1e3, 2),
                                   "share_over_2mm": float((pen_hold < -0.002).mean())},
        "penetration_any_frame_mm": {"worst": round(-pen_all.min() * 1e3, 2),
                                     "median": round(-np.median(pen_all) * 1e3, 2),
                                     "share_over_2mm": float((pen_all < -0.002).mean()),
                                     "share_over_5mm": float((pen_all < -0.005).mean())},
        "tips_on_object_min": {"min": int(min(h["tips_on_min"] for h in hold)),
                               "share_ge_3": float(np.mean([h["tips_on_min"] >= 3 for h in hold]))},
        "attachment_drift": {"max_m": max(h["drift"][0] for h in hold), "max_rad": max(h["drift"][1] for h in hold)},
        "table_clearance_min_mm": {"hands": round(min(h["table"] for h in per_hand) * 1e3, 2),
                                   "object": round(min(r["object_lowest"] for r in rows) * 1e3, 2)},
        "contact_points": {"mean": float(np.mean([r["contact_points"] for r in rows])),
                           "min": int(min(r["contact_points"] for r in rows))},
        "lengths": {"min": int(min(r["length"] for r in rows)), "max": int(max(r["length"] for r in rows))},
    }
    print(json.dumps(summary, indent=1))
    bad = [(i, r["verb"], r["category"], s, round(r[s]["min_sdf_all"] * 1e3, 1)) for i, r in enumerate(rows)
           for s in ("right", "left") if s in r and r[s]["min_sdf_all"] < -0.005]
    if bad:
        print("frames with > 5 mm penetration:", bad[:20])
    return 0


if __name__ == "__main__":
    sys.exit(main())
