"""The generated dataset: sequences, labels for every stage, train / held-out splits, storage.

    /usr/bin/python3 weights_tools/synth/generate_dataset.py --seed 0 --count 10000 --out DIR
    data = dataset.load("DIR/train.npz")
    item = data.item(0)     # the release's per-sample layout (x_lhand [150, 99], cov_map [1024], ...)

Per sequence (labels for every stage of the release's training):

* text, verb, hand type (is_lhand, is_rhand), length (frames, 30 fps, <= 150), the object;
* x_lhand / x_rhand [L, 99] = [t | rot6d x 16] (only for present hands; the release's
  zeros elsewhere), x_obj [L, 10] = [t | rot6d | articulation angle] (p' = R p + t; angle 0
  for rigid objects: a 9-feature model takes x_obj[:, :9]);
* contact over the object's 1024 points: point k is in contact when some joint of a
  present hand (16 joints + 5 tips) comes closer than 0.02 m (strict) in some frame, as
  the release labels it (``lib/utils/proc.py`` ``get_contact_info``: cdist of the posed
  sampled points and the 21 joints, ``< 0.02``; the map is the union over frames and
  hands). Also per hand.

Objects (one table per file): the mesh (vertices, faces, normals, part labels), the
1024 points (farthest point sampling of the mesh vertices exactly as
``reference/geometry.py`` / ``include/text2hoi/geometry.hpp``), their part labels and
vertex indices, rest pose, category and size.

Splits: "train" never uses HELDOUT_CATEGORY, objects.HELDOUT_SIZES or
text.HELDOUT_TEMPLATES; "heldout" sequences have at least one of the three (flags per
sequence say which). Each sequence is drawn from its own generator seeded by (seed,
split, index), so a dataset is the same whatever the number of worker processes.

Storage (``numpy.savez_compressed``, one file per split): per-sequence arrays [N];
frames of all sequences concatenated ([sum L, ...], ``frame_start`` [N + 1]); hand
frames only for present hands (``lhand_start`` / ``rhand_start`` [N + 1] into
``x_lhand`` / ``x_rhand``); float16 by default (``--dtype float32`` to keep full
precision); contact maps bit-packed ([N, 128] uint8, ``np.unpackbits``); ``meta``: a
JSON string of the settings and conventions.
"""

import json
import os
import sys

import numpy as np

from . import hand as handlib
from . import interactions as inter
from . import objects
from . import text

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from reference import geometry  # noqa: E402

__all__ = ["HELDOUT_CATEGORY", "Spec", "plan", "object_table", "contact_maps", "generate_split", "save", "load",
           "Dataset", "CONTACT_THRESHOLD", "NUM_POINTS"]

HELDOUT_CATEGORY = "can"
CONTACT_THRESHOLD = 0.02
NUM_POINTS = 1024
SPLITS = {"train": 0, "heldout": 1}
VERB_ORDER = tuple(inter.VERBS)


class Spec(dict):
    """What one sequence is (drawn before any geometry)."""


def _rng(seed, split, index):
    return np.random.default_rng([int(seed), SPLITS[split], int(index)])


def plan(seed, split, index):
    """The spec of sequence ``index`` of ``split``: verb (uniform), category (uniform among
    those affording the verb), size, hand type, prompt; held-out sequences have at least
    one held-out factor."""
    rng = _rng(seed, split, index)
    train_cats = [c for c in objects.CATEGORIES if c != HELDOUT_CATEGORY]
    train_sizes = [s for s in range(objects.NUM_SIZES) if s not in objects.HELDOUT_SIZES]
    while True:
        if split == "train":
            size = train_sizes[int(rng.integers(len(train_sizes)))]
        else:
            size = int(rng.integers(objects.NUM_SIZES))
        # The verb first (uniform), then one of the categories that afford it.
        verb = VERB_ORDER[int(rng.integers(len(VERB_ORDER)))]
        cats = [c for c in (train_cats if split == "train" else objects.CATEGORIES)
                if verb in objects.CATALOGUE[c].verbs]
        cat = cats[int(rng.integers(len(cats)))]
        types = inter.VERBS[verb].hand_types
        hand_type = types[int(rng.integers(len(types)))]
        names = objects.CATALOGUE[cat].synonyms
        name = names[int(rng.integers(len(names)))]
        first = "right" if rng.random() < 0.5 else "left"
        prompt, template = text.prompt(rng, verb, hand_type, name, split, first)
        flags = (template in text.HELDOUT_TEMPLATES, size in objects.HELDOUT_SIZES, cat == HELDOUT_CATEGORY)
        if split == "train" or any(flags):
            break
    return Spec(category=cat, size=size, verb=verb, hand_type=hand_type, name=name, first=first, text=prompt,
                template=template, heldout=flags, seed=int(rng.integers(2 ** 63 - 1)))


# ---------------------------------------------------------------------------------
# Objects and contact labels
# ---------------------------------------------------------------------------------

_POINTS = {}


def object_points(obj):
    """(points [1024, 3] float32, vertex index [1024], top labels [1024]) of ``obj``."""
    if obj.name not in _POINTS:
        pts, vid, top = geometry.sample_object_points(obj.vertices.astype(np.float32), obj.faces, NUM_POINTS,
                                                      seed=0, vertex_top=obj.part)
        _POINTS[obj.name] = (pts, vid, top)
    return _POINTS[obj.name]


def contact_maps(seq, obj, hands):
    """{side: contact [1024] bool} per present hand (the release's rule, module docstring).

    Computed in the object's frame, |R p + t - j| = |p - R^T (j - t)| (and the lid's
    points against joints turned back by the lid's angle): the joints move, not the
    1024 points, and only joints near the object count."""
    points, _, top = object_points(obj)
    points = points.astype(np.float64)
    top = np.zeros(len(points), bool) if top is None else top.astype(bool)
    reach = np.linalg.norm(points, axis=1).max() + CONTACT_THRESHOLD
    out = {}
    for side in seq.rot:
        _, joints = hands[side].forward(seq.rot[side], seq.wrist[side], vertices=np.zeros(0, dtype=np.int64))
        local = np.einsum("lji,lkj->lki", seq.obj_rot, joints - seq.obj_t[:, None])  # [L, 21, 3]
        hit = np.zeros(len(points), dtype=bool)
        for sel, turn in ((~top, False), (top, True)):
            if not sel.any():
                continue
            j = local
            if turn:  # top points p_art = A p: compare p with A^T j
                c, s = np.cos(seq.angle), np.sin(seq.angle)
                art = np.zeros((len(c), 3, 3))
                art[:, 0, 0], art[:, 0, 1], art[:, 1, 0], art[:, 1, 1], art[:, 2, 2] = c, s, -s, c, 1.0
                j = np.einsum("lji,lkj->lki", art, local)
            j = j.reshape(-1, 3)
            j = j[np.linalg.norm(j, axis=1) < reach]
            if len(j):
                p = points[sel]
                d2 = (p ** 2).sum(1)[:, None] + (j ** 2).sum(1)[None] - 2 * p @ j.T
                hit[sel] = d2.min(1) < CONTACT_THRESHOLD ** 2
        out[side] = hit
    return out


def object_table():
    """Every object instance, in catalogue order: dict of arrays (ragged meshes)."""
    objs = [objects.make(c, s) for c in objects.CATEGORIES for s in range(objects.NUM_SIZES)]
    pts = [object_points(o) for o in objs]
    vstart = np.cumsum([0] + [len(o.vertices) for o in objs])
    fstart = np.cumsum([0] + [len(o.faces) for o in objs])
    return {
        "obj_name": np.array([o.name for o in objs]),
        "obj_category": np.array([o.category for o in objs]),
        "obj_size": np.array([o.size for o in objs], dtype=np.int16),
        "obj_articulated": np.array([o.articulated for o in objs]),
        "obj_rest_rotation": np.stack([o.rest_rotation for o in objs]).astype(np.float32),
        "obj_rest_translation": np.stack([o.rest_translation for o in objs]).astype(np.float32),
        "obj_points": np.stack([p[0] for p in pts]).astype(np.float32),
        "obj_point_vertex": np.stack([p[1] for p in pts]).astype(np.int32),
        "obj_point_top": np.stack([p[2] for p in pts]).astype(np.uint8),
        "obj_vertex_start": vstart.astype(np.int64),
        "obj_vertices": np.concatenate([o.vertices for o in objs]).astype(np.float32),
        "obj_normals": np.concatenate([o.normals for o in objs]).astype(np.float16),
        "obj_part": np.concatenate([o.part for o in objs]).astype(np.uint8),
        "obj_face_start": fstart.astype(np.int64),
        "obj_faces": np.concatenate([o.faces for o in objs]).astype(np.int32),
    }


def object_index(category, size):
    return objects.CATEGORIES.index(category) * objects.NUM_SIZES + int(size)


# ---------------------------------------------------------------------------------
# Generation
# ---------------------------------------------------------------------------------

def generate_one(lib, spec):
    """(Sequence, {side: contact}) for a spec."""
    obj = objects.make(spec["category"], spec["size"])
    rng = np.random.default_rng(spec["seed"])
    if spec["verb"] == "pass":
        seq = inter.generate(lib, obj, "pass", "both", rng, first=spec["first"])
    else:
        seq = inter.generate(lib, obj, spec["verb"], spec["hand_type"], rng)
    return seq, contact_maps(seq, obj, lib.hands)


def generate_split(lib, seed, split, count, start=0):
    """Sequences ``start`` .. ``start + count`` of a split: list of (spec, Sequence, contacts)."""
    out = []
    for i in range(start, start + count):
        spec = plan(seed, split, i)
        seq, contact = generate_one(lib, spec)
        out.append((spec, seq, contact))
    return out


def pack(results, dtype=np.float16):
    """Arrays of a split from generate_split's results."""
    n = len(results)
    lengths = np.array([seq.length for _, seq, _ in results], dtype=np.int64)
    arr = {
        "text": np.array([spec["text"] for spec, _, _ in results]),
        "verb": np.array([spec["verb"] for spec, _, _ in results]),
        "hand_type": np.array([spec["hand_type"] for spec, _, _ in results]),
        "object_name": np.array([spec["name"] for spec, _, _ in results]),
        "category": np.array([spec["category"] for spec, _, _ in results]),
        "size": np.array([spec["size"] for spec, _, _ in results], dtype=np.int16),
        "object_index": np.array([object_index(spec["category"], spec["size"]) for spec, _, _ in results],
                                 dtype=np.int32),
        "template": np.array([spec["template"] for spec, _, _ in results], dtype=np.int16),
        "heldout_flags": np.array([spec["heldout"] for spec, _, _ in results], dtype=bool).reshape(n, 3),
        "seq_seed": np.array([spec["seed"] for spec, _, _ in results], dtype=np.int64),
        "first_hand": np.array([spec["first"] if spec["verb"] == "pass" else "" for spec, _, _ in results]),
        "is_lhand": np.array(["left" in seq.rot for _, seq, _ in results], dtype=np.uint8),
        "is_rhand": np.array(["right" in seq.rot for _, seq, _ in results], dtype=np.uint8),
        "length": lengths.astype(np.int16),
        "frame_start": np.concatenate([[0], np.cumsum(lengths)]),
        "x_obj": np.concatenate([seq.x_obj for _, seq, _ in results]).astype(dtype),
    }
    for side, key in (("left", "lhand"), ("right", "rhand")):
        rows = [seq.x_hand[side] for _, seq, _ in results if side in seq.x_hand]
        counts = [seq.length if side in seq.x_hand else 0 for _, seq, _ in results]
        arr[f"x_{key}"] = (np.concatenate(rows) if rows else np.zeros((0, 99))).astype(dtype)
        arr[f"{key}_start"] = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        arr[f"holding_{key}"] = np.concatenate(
            [seq.holding[side] for _, seq, _ in results if side in seq.holding] or [np.zeros(0, bool)])
    for key, sides in (("contact", ("left", "right")), ("contact_lhand", ("left",)), ("contact_rhand", ("right",))):
        maps = np.zeros((n, NUM_POINTS), dtype=bool)
        for k, (_, _, contact) in enumerate(results):
            for side in sides:
                if side in contact:
                    maps[k] |= contact[side]
        arr[key] = np.packbits(maps, axis=1)
    return arr


def meta(seed, split, count, hands, hand_path, dtype):
    return {
        "generator": "weights_tools/synth", "seed": int(seed), "split": split, "count": int(count),
        "fps": inter.FPS, "max_frames": inter.MAX_FRAMES, "num_points": NUM_POINTS,
        "contact_threshold": CONTACT_THRESHOLD, "contact_rule": "min over frames and 21 joints of |p - j| < 0.02",
        "object_rotation": "direct", "object_features": 10, "articulation_axis": [0, 0, -1],
        "hand_digest": handlib.hand_digest(hand_path), "hand_flat_mean": bool(hands["right"].flat_hand_mean),
        "hand_org_left": hands["left"].joints[0].tolist(), "hand_org_right": hands["right"].joints[0].tolist(),
        "heldout_category": HELDOUT_CATEGORY, "heldout_sizes": list(objects.HELDOUT_SIZES),
        "heldout_templates": list(text.HELDOUT_TEMPLATES), "dtype": np.dtype(dtype).name,
        "heldout_flags": ["template", "size", "category"],
    }


def save(path, arrays, info):
    arrays = dict(arrays)
    arrays.update(object_table())
    arrays["meta"] = np.array(json.dumps(info))
    tmp = path + ".tmp.npz"
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


class Dataset:
    """A loaded split with per-sequence access in the release's layout."""

    def __init__(self, arrays):
        self.a = arrays
        self.meta = json.loads(str(arrays["meta"]))

    def __len__(self):
        return len(self.a["length"])

    def contact(self, i, key="contact"):
        return np.unpackbits(self.a[key][i])[:NUM_POINTS].astype(bool)

    def frames(self, i, key):
        """x_obj / x_lhand / x_rhand of sequence i ([L, F] float32; None for an absent hand)."""
        a = self.a
        if key == "x_obj":
            s, e = a["frame_start"][i], a["frame_start"][i + 1]
            return a["x_obj"][s:e].astype(np.float32)
        start = a[key[2:] + "_start"]
        if start[i] == start[i + 1]:
            return None
        return a[key][start[i]:start[i + 1]].astype(np.float32)

    def holding(self, i, hand):
        """[L] bool of sequence i: the hand ("lhand" / "rhand") holds the object (None if absent)."""
        start = self.a[hand + "_start"]
        if start[i] == start[i + 1]:
            return None
        return self.a["holding_" + hand][start[i]:start[i + 1]].astype(bool)

    def object_points(self, i):
        k = self.a["object_index"][i]
        return self.a["obj_points"][k], self.a["obj_point_top"][k]

    def object_mesh(self, k):
        a = self.a
        vs, ve = a["obj_vertex_start"][k], a["obj_vertex_start"][k + 1]
        fs, fe = a["obj_face_start"][k], a["obj_face_start"][k + 1]
        return a["obj_vertices"][vs:ve], a["obj_faces"][fs:fe], a["obj_part"][vs:ve]

    def item(self, i, max_frames=inter.MAX_FRAMES):
        """The release's per-sample dict: text, is_lhand/is_rhand, nframes, x_lhand /
        x_rhand [150, 99] and x_obj [150, 10] zero-padded, valid masks, obj_pc, cov_map."""
        a = self.a
        length = int(a["length"][i])
        out = {"text": str(a["text"][i]), "is_lhand": int(a["is_lhand"][i]), "is_rhand": int(a["is_rhand"][i]),
               "nframes": length, "verb": str(a["verb"][i]), "object_index": int(a["object_index"][i])}
        for key, width in (("x_lhand", 99), ("x_rhand", 99), ("x_obj", 10)):
            pad = np.zeros((max_frames, width), dtype=np.float32)
            x = self.frames(i, key)
            if x is not None:
                pad[:length] = x
            out[key] = pad
        frames = np.arange(max_frames) < length
        out["valid_mask_lhand"] = frames & bool(out["is_lhand"])
        out["valid_mask_rhand"] = frames & bool(out["is_rhand"])
        out["valid_mask_obj"] = frames
        pts, top = self.object_points(i)
        out["obj_pc"], out["obj_pc_top"] = pts, top
        out["cov_map"] = self.contact(i).astype(np.float32)
        return out


def load(path):
    with np.load(path, allow_pickle=False) as f:
        return Dataset({k: f[k] for k in f.files})
