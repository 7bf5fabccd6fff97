"""One interaction as the metrics read it: the release's vectors decoded into poses.

    seq = from_dataset(data, i, hands)                        # a held-out ground truth
    gen = read_generation("out.json")                         # the CLI's --json
    seq = from_generation(gen, hands, "direct", labels(data, i))   # its output hands (refined, settled)
    seq = from_generation(gen, hands, "direct", labels(data, i), key="coarse")   # before the refiner

Both give a ``synth.interactions.Sequence`` (rotations, wrists, object pose in the direct
form p' = R p + t, lid angle), so ``synth.quality`` and ``synth.hand`` compute on them as
on the generator's own sequences. Hand vectors are [t | rot6d x 16] with translation =
wrist - J_0 (``synth.hand.Hand.encode``, decoded here); object vectors [t | rot6d | angle];
a model with ``text2hoi.dataset.object_rotation = transpose`` poses p' = R^T p + t, so its R
is transposed into the direct form. The held-out split's labels (verb, category, size,
per-frame holding) come with either.
"""

import json

import numpy as np
import torch

from reference.refiner import rot6d_to_rotmat
from synth import hand as handlib
from synth import interactions

__all__ = ["decode_hand", "decode_object", "labels", "from_dataset", "read_generation", "from_generation",
           "JOINT_TOLERANCE"]

JOINT_TOLERANCE = 1e-4  # m: our hand layer against the joints the CLI wrote (float32 there)
SIDES = (("left", "x_lhand", "lhand"), ("right", "x_rhand", "rhand"))


def _rotmat(x6):
    return rot6d_to_rotmat(torch.as_tensor(np.asarray(x6, dtype=np.float64))).numpy()


def decode_hand(hand, x):
    """(rotations [L, 16, 3, 3], wrist [L, 3]) of hand vectors x [L, 99]: the inverse of
    ``Hand.encode`` (the release's mean pose added back in axis-angle space when not flat)."""
    x = np.asarray(x, dtype=np.float64)
    rot = _rotmat(x[:, 3:].reshape(len(x), 16, 6))
    if not hand.flat_hand_mean:
        aa = handlib.rotmat_to_axis_angle(rot[:, 1:]) + hand.hands_mean.reshape(15, 3)
        rot = np.concatenate([rot[:, :1], handlib.axis_angle_to_rotmat(aa)], 1)
    return rot, x[:, :3] + hand.joints[0]


def decode_object(x, rotation):
    """(R [L, 3, 3] in the direct form, t [L, 3], lid angle [L]) of object vectors [L, 9 | 10]."""
    x = np.asarray(x, dtype=np.float64)
    rot = _rotmat(x[:, 3:9])
    if rotation == "transpose":
        rot = np.swapaxes(rot, 1, 2)
    elif rotation != "direct":
        raise ValueError(f"object rotation {rotation!r}: expected direct or transpose")
    angle = x[:, 9] if x.shape[1] > 9 else np.zeros(len(x))
    return rot, x[:, :3], angle


def labels(data, i):
    """(verb, category, size) of item ``i`` of a loaded split: what a Sequence is named by."""
    a = data.a
    return str(a["verb"][i]), str(a["category"][i]), int(a["size"][i])


def _sequence(names, x_obj, x_hands, hands, rotation, holding):
    obj_rot, obj_t, angle = decode_object(x_obj, rotation)
    rot, wrist = {}, {}
    for side, x in x_hands.items():
        rot[side], wrist[side] = decode_hand(hands[side], x)
    present = tuple(s for s in ("right", "left") if s in x_hands)
    hand_type = "both" if len(present) == 2 else present[0]
    verb, category, size = names
    seq = interactions.Sequence(verb, hand_type, category, size, len(obj_t), obj_rot, obj_t, angle, rot, wrist, holding,
                                {})
    seq.x_obj = np.asarray(x_obj, dtype=np.float64)
    seq.x_hand = {s: np.asarray(x, dtype=np.float64) for s, x in x_hands.items()}
    return seq


def from_dataset(data, i, hands):
    """Sequence ``i`` of a loaded split (``synth.dataset.Dataset``), its holding flags included."""
    x_hands, holding = {}, {}
    for side, key, short in SIDES:
        x = data.frames(i, key)
        if x is not None:
            x_hands[side] = x
            holding[side] = data.holding(i, short)
    return _sequence(labels(data, i), data.frames(i, "x_obj"), x_hands, hands, data.meta["object_rotation"], holding)


def read_generation(path):
    """The CLI's JSON (include/text2hoi/export.hpp)."""
    with open(path) as f:
        return json.load(f)


def from_generation(gen, hands, rotation, names, key="params"):
    """A generation (``read_generation``) as a Sequence named by ``names`` ((verb, category,
    size), e.g. ``labels`` of the held-out item it was generated for): ``key``
    "params" (the output: refined, then settled), "refined" (the refiner's, what --no-settle
    gives) or "coarse" (the sampler's, what --no-refine --no-settle gives), with the object
    path those give: the held one for "params", the sampler's ("coarse", when the JSON has
    it) for the others. The output hands' joints must equal the JSON's (our hand layer is
    the CLI's)."""
    x_hands = {side: np.asarray(gen[side][key], dtype=np.float64) for side, _, _ in SIDES if side in gen}
    obj = gen["object"]["params" if key == "params" or "coarse" not in gen["object"] else "coarse"]
    seq = _sequence(names, np.asarray(obj, dtype=np.float64), x_hands, hands, rotation, {})
    if key == "params":
        for side in x_hands:
            _, joints = hands[side].forward(seq.rot[side], seq.wrist[side], vertices=np.zeros(0, dtype=np.int64))
            err = float(np.abs(joints - np.asarray(gen[side]["joints"])).max())
            if err > JOINT_TOLERANCE:
                raise AssertionError(f"{side} hand: our hand layer is {err:.2e} m from the CLI's joints: the weight "
                                     "file's hand layer and synth.hand disagree")
    return seq
