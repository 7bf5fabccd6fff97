"""Tests of the synthetic training-data generator (weights_tools/synth).

Objects closed with outward normals and a consistent inside test; the articulation as
the release poses it; the hand layer equal to reference/mano.py; grasps without
penetration and with fingertips on the object; every verb's sequences: lengths in range,
proper rotations, the object rigidly attached while held, no penetration while held,
contact labels equal to an independent recomputation (reference modules, from the
stored vectors); text splits; determinism from the seed; the stored dataset's layout.

Run:  /usr/bin/python3 -m unittest weights_tools/tests/test_synth.py     (~30-60 s)
Needs the open hand's source (npm ci in weights_tools/open_hand) or $T2H_SYNTH_HAND.
"""

import os
import sys
import tempfile
import unittest

import numpy as np
import torch

torch.set_num_threads(1)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from reference import mano, refiner  # noqa: E402
from synth import dataset, grasp, hand, interactions, objects, quality, text  # noqa: E402

_STATE = {}


def _hands():
    if "hands" not in _STATE:
        try:
            path = hand.default_hand_path()
        except (OSError, SystemExit) as e:  # the GLB is not installed
            raise unittest.SkipTest(f"no hand model: {e}")
        _STATE["path"] = path
        _STATE["hands"] = hand.load_hands(path)
        _STATE["lib"] = interactions.GraspLibrary(_STATE["hands"])  # in memory, no disk cache
    return _STATE["hands"]


def _lib():
    _hands()
    return _STATE["lib"]


# Cheap objects for the sequence tests: (category, size, verb, hand type).
CASES = (
    ("cylinder", 1, "pick_up", "right"),
    ("box", 0, "put_down", "left"),
    ("ball", 1, "pass", "both"),
    ("mug", 0, "pour", "right"),
    ("bottle", 7, "pour", "both"),
    ("phone", 0, "shake", "left"),
    ("cylinder", 1, "inspect", "both"),
    ("bottle", 0, "drink", "left"),
    ("lidbox", 0, "open", "both"),
    ("knife", 0, "hand_over", "right"),
)


def _sequences():
    if "seqs" not in _STATE:
        lib = _lib()
        out = []
        for k, (cat, size, verb, ht) in enumerate(CASES):
            obj = objects.make(cat, size)
            seq = interactions.generate(lib, obj, verb, ht, np.random.default_rng(100 + k))
            out.append((obj, seq, dataset.contact_maps(seq, obj, lib.hands)))
        _STATE["seqs"] = out
    return _STATE["seqs"]


class ObjectTests(unittest.TestCase):
    def test_meshes_closed_outward_and_sized(self):
        for cat in objects.CATEGORIES:
            for size in (0, objects.NUM_SIZES - 1):
                o = objects.make(cat, size)
                ok, msg = objects.check_closed(o.faces)
                self.assertTrue(ok, f"{o.name}: {msg}")
                v, f = o.vertices, o.faces
                volume = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6
                self.assertGreater(volume, 0, o.name)
                self.assertTrue(1024 <= len(v) <= 4500, f"{o.name}: {len(v)} vertices")
                np.testing.assert_allclose(np.linalg.norm(o.normals, axis=1), 1.0, atol=1e-9)
                # Each part is closed with outward normals: stepping along the normal leaves it.
                start = 0
                for part in o.parts:
                    sl = slice(start, start + len(part.vertices))
                    start += len(part.vertices)
                    pv, pn = v[sl], o.normals[sl]
                    self.assertLess(np.abs(part.sdf(pv)).max(), 1e-4, o.name)
                    self.assertTrue((part.sdf(pv + 2e-4 * pn) > 0).all(), o.name)
                    self.assertTrue((part.sdf(pv - 2e-4 * pn) < 0).all(), o.name)
                # The union's sdf is zero on the union's surface (most vertices).
                self.assertGreater((np.abs(o.sdf(v)) < 1e-5).mean(), 0.8, o.name)
                # Resting on the table.
                rest = v @ o.rest_rotation.T + o.rest_translation
                self.assertAlmostEqual(rest[:, 2].min(), 0.0, places=6, msg=o.name)

    def test_sdf_cutoff_is_a_lower_bound(self):
        o = objects.make("mug", 3)
        p = np.random.default_rng(0).uniform(-0.12, 0.18, (3000, 3))
        exact, fast = o.sdf(p), o.sdf(p, cutoff=0.01)
        near = exact < 0.01
        np.testing.assert_allclose(fast[near], exact[near])
        self.assertTrue((fast[~near] <= exact[~near] + 1e-12).all() and (fast[~near] >= 0.01).all())

    def test_articulation_follows_the_release(self):
        o = objects.make("lidbox", 3)
        self.assertTrue(o.articulated and o.part.any() and not o.part.all())
        angle = 0.9
        x_obj = torch.zeros(1, 1, 10, dtype=torch.float64)
        x_obj[..., 3], x_obj[..., 6], x_obj[..., 9] = 1.0, 1.0, angle  # identity rotation
        ref = refiner.transform_object_points(x_obj, torch.as_tensor(o.vertices)[None], "arctic",
                                              torch.as_tensor(o.part)[None])[0, 0].numpy()
        np.testing.assert_allclose(o.posed_vertices(angle), ref, atol=1e-12)
        # The lid is outside the body when open, and the sdf follows it.
        lid = o.posed_vertices(angle)[o.part == 1]
        self.assertTrue((np.abs(o.sdf(lid, angle)) < 1e-9).all())
        self.assertGreater(lid[:, 1].max(), 0.05)

    def test_catalogue(self):
        self.assertGreaterEqual(len(objects.CATEGORIES), 11)
        for name, c in objects.CATALOGUE.items():
            self.assertTrue(c.synonyms and c.ranges and c.verbs, name)
        self.assertIn("open", objects.CATALOGUE["lidbox"].verbs)


class HandTests(unittest.TestCase):
    def test_matches_reference_layer(self):
        hands = _hands()
        f = __import__("t2h_gguf").read(_STATE["path"])
        rng = np.random.default_rng(1)
        for side, h in hands.items():
            model = {k: f.tensor(f"hand.{side}.{k}") for k in ("v_template", "shapedirs", "J_regressor", "weights",
                                                              "hands_mean")}
            model["posedirs"] = f.tensor(f"hand.{side}.posedirs").reshape(h.num_vertices, 3, -1)
            model["kintree_table"] = np.stack([h.parents, np.arange(16)])
            layer = mano.ManoLayer(model, h.flat_hand_mean, h.tips)
            rot = hand.axis_angle_to_rotmat(rng.normal(0, 0.6, (3, 16, 3)))
            wrist = rng.normal(0, 0.2, (3, 3))
            verts, joints = h.forward(rot, wrist)
            rv, rj = layer.forward_network(torch.tensor(h.encode(rot, wrist), dtype=torch.float32))
            np.testing.assert_allclose(verts, rv.numpy(), atol=2e-6)
            np.testing.assert_allclose(joints, rj.numpy(), atol=2e-6)

    def test_rotation_helpers_match_reference(self):
        rng = np.random.default_rng(2)
        axes = rng.normal(size=(200, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        aa = axes * rng.uniform(0, np.pi, (200, 1))
        aa[:3] = [[0, 0, 0], [np.pi, 0, 0], [0, 1e-9, 0]]
        r = hand.axis_angle_to_rotmat(aa)
        np.testing.assert_allclose(r, mano.axis_angle_to_rotmat(torch.as_tensor(aa)).numpy(), atol=1e-12)
        np.testing.assert_allclose(hand.rotmat_to_axis_angle(r)[1:], mano.rotmat_to_axis_angle(torch.as_tensor(r)).numpy()[1:],
                                   atol=1e-9)
        np.testing.assert_allclose(hand.axis_angle_to_rotmat(hand.rotmat_to_axis_angle(r)), r, atol=1e-9)

    def test_frames(self):
        for side, h in _hands().items():
            frame = np.stack([h.forward_dir, h.lateral, h.palm], 1)
            # palm = sign * (lateral x forward): the frame's determinant is -sign.
            self.assertAlmostEqual(np.linalg.det(frame), -h.sign, places=9, msg=side)
            # The fingers close towards the palm.
            rot = np.tile(np.eye(3), (1, 16, 1, 1))
            for f, chain in enumerate(hand.FINGER_JOINTS[:4]):
                for j in chain:
                    rot[0, j] = hand.rotation(h.flex_axis[f], 1.0)
            _, joints = h.forward(rot, h.joints[0][None])
            tips = joints[0, 16:20] - h.joints[0]
            self.assertTrue((tips @ h.palm > 0.03).all(), side)


class GraspTests(unittest.TestCase):
    def test_grasps_touch_without_penetrating(self):
        hands = _hands()
        for cat, size, site, side in (("cylinder", 1, "side0_0", "right"), ("box", 0, "top", "left"),
                                      ("ball", 1, "side", "right")):
            o = objects.make(cat, size)
            g = _lib().get(o, site, side)
            verts, _ = hands[side].forward(g.rot[None], g.wrist[None])
            d = o.sdf(verts[0])
            self.assertGreaterEqual(d.min(), -0.002, f"{cat} {site} {side}: {d.min() * 1e3:.2f} mm inside")
            tips = d[hands[side].tips]
            self.assertGreaterEqual(int((tips < 0.005).sum()), 3, f"{cat} {site} {side}: tips {tips}")
            self.assertTrue(g.touching[5], f"{cat} {site} {side}: the thumb does not touch")
            # The closing motion starts open and ends closed, clear of the object and above
            # the table throughout.
            np.testing.assert_allclose(g.closing[0], g.open_rot, atol=1e-12)
            np.testing.assert_allclose(g.closing[-1], g.rot, atol=1e-12)
            self.assertEqual(g.settle[0], 0.0)
            self.assertAlmostEqual(g.settle[-1], 0.0, places=12)
            v, _ = hands[side].forward(g.closing, g.wrist - g.settle[:, None] * g.normal, with_joints=False)
            self.assertGreaterEqual(o.sdf(v.reshape(-1, 3)).min(), -0.002, f"{cat} {site} {side} closing")
            self.assertGreaterEqual((v.reshape(-1, 3) @ o.rest_rotation.T + o.rest_translation)[:, 2].min(), -1e-6)


class SequenceTests(unittest.TestCase):
    def test_lengths_and_rotations(self):
        for obj, seq, _ in _sequences():
            lo, hi = interactions.VERBS[seq.verb].lengths
            self.assertTrue(lo <= seq.length <= hi <= interactions.MAX_FRAMES, (seq.verb, seq.length))
            self.assertEqual(seq.x_obj.shape, (seq.length, 10))
            np.testing.assert_allclose(np.linalg.det(seq.obj_rot), 1.0, atol=1e-9)
            for side in seq.rot:
                self.assertEqual(seq.x_hand[side].shape, (seq.length, 99))
                np.testing.assert_allclose(np.linalg.det(seq.rot[side]), 1.0, atol=1e-9)
                self.assertTrue(seq.holding[side].any(), f"{seq.verb}: the {side} hand never holds")
            # Never below the table: the object, and the hands.
            lowest = min((obj.posed_vertices(float(seq.angle[f])) @ seq.obj_rot[f].T + seq.obj_t[f])[:, 2].min()
                         for f in range(seq.length))
            self.assertGreaterEqual(lowest, -1e-3, seq.verb)
            for side in seq.rot:
                self.assertGreaterEqual(quality.table_clearance(seq, _hands(), side), -3e-3, seq.verb)
            # Smooth at 30 fps: no jumps of the object or the wrists.
            self.assertLess(np.abs(np.diff(seq.obj_t, axis=0)).max(), 0.05, seq.verb)
            for side in seq.rot:
                self.assertLess(np.abs(np.diff(seq.wrist[side], axis=0)).max(), 0.06, seq.verb)
            expected = {"right": ("right",), "left": ("left",), "both": ("left", "right")}[seq.hand_type]
            self.assertEqual(tuple(sorted(seq.rot)), expected)

    def test_holding_is_rigid_and_does_not_penetrate(self):
        hands = _hands()
        for obj, seq, _ in _sequences():
            for side in seq.rot:
                drift_t, drift_r = quality.attachment_drift(seq, side)
                self.assertLess(drift_t, 1e-9, seq.verb)
                self.assertLess(drift_r, 1e-7, seq.verb)
                hold = np.flatnonzero(seq.holding[side])
                d = quality.hand_object_sdf(seq, obj, hands, side, hold)
                self.assertGreaterEqual(d.min(), -0.002, f"{seq.verb} {side}: {d.min() * 1e3:.2f} mm")
                tips = d[:, hands[side].tips]
                self.assertGreaterEqual(int((tips < grasp.TOUCH).sum(1).min()), 3, f"{seq.verb} {side}")
            # The object moves only while held (or its lid, while a hand holds the lid).
            held = np.any([seq.holding[s] for s in seq.rot], axis=0)
            moved = np.linalg.norm(np.diff(seq.obj_t, axis=0), axis=1) > 1e-12
            self.assertFalse((moved & ~held[1:] & ~held[:-1]).any(), seq.verb)
            if seq.verb == "open":
                self.assertGreater(seq.angle.max(), 1.0)

    def test_contact_labels(self):
        """The release's rule recomputed from the stored vectors with the reference modules."""
        hands = _hands()
        f = __import__("t2h_gguf").read(_STATE["path"])
        for obj, seq, contact in _sequences():
            pts, _, top = dataset.object_points(obj)
            x_obj = torch.as_tensor(seq.x_obj)[None]
            posed = refiner.transform_object_points(x_obj, torch.as_tensor(pts, dtype=torch.float64)[None],
                                                    "arctic", torch.as_tensor(top)[None])[0].numpy()
            for side in seq.rot:
                h = hands[side]
                model = {k: f.tensor(f"hand.{side}.{k}") for k in ("v_template", "shapedirs", "J_regressor",
                                                                  "weights", "hands_mean")}
                model["posedirs"] = f.tensor(f"hand.{side}.posedirs").reshape(h.num_vertices, 3, -1)
                model["kintree_table"] = np.stack([h.parents, np.arange(16)])
                layer = mano.ManoLayer(model, h.flat_hand_mean, h.tips)
                _, joints = layer.forward_network(torch.tensor(seq.x_hand[side], dtype=torch.float32))
                d = np.linalg.norm(posed[:, :, None] - joints.numpy()[:, None].astype(np.float64), axis=-1).min((0, 2))
                expect = d < dataset.CONTACT_THRESHOLD
                clear = np.abs(d - dataset.CONTACT_THRESHOLD) > 1e-5
                np.testing.assert_array_equal(contact[side][clear], expect[clear], f"{seq.verb} {side}")
                # Every present hand touches its object, where it holds it.
                self.assertGreater(int(contact[side].sum()), 10, f"{seq.verb} {side}")

    def test_determinism(self):
        lib = _lib()
        obj = objects.make("cylinder", 1)
        a = interactions.generate(lib, obj, "shake", "right", np.random.default_rng(7))
        b = interactions.generate(lib, obj, "shake", "right", np.random.default_rng(7))
        c = interactions.generate(lib, obj, "shake", "right", np.random.default_rng(8))
        self.assertEqual(interactions.sequence_digest(a), interactions.sequence_digest(b))
        self.assertNotEqual(interactions.sequence_digest(a), interactions.sequence_digest(c))
        self.assertEqual(dataset.plan(3, "train", 11), dataset.plan(3, "train", 11))
        self.assertNotEqual(dataset.plan(3, "train", 11), dataset.plan(4, "train", 11))

    def test_mean_blur(self):
        # Two right-hand pick-ups of a mug, 3 and 2 frames held, the second's hand 2 cm off in x;
        # a left-hand one alone in its group.
        x_r = np.zeros((5, 99), np.float32)
        x_r[3:, 0] = 0.02
        arrays = {"meta": "{}", "length": np.array([3, 2, 2]), "frame_start": np.array([0, 3, 5, 7]),
                  "x_obj": np.zeros((7, 10), np.float32), "category": np.array(["mug"] * 3),
                  "verb": np.array(["pick_up"] * 3), "hand_type": np.array(["right", "right", "left"]),
                  "first_hand": np.array([""] * 3), "rhand_start": np.array([0, 3, 5, 5]), "x_rhand": x_r,
                  "holding_rhand": np.ones(5, bool), "lhand_start": np.array([0, 0, 0, 2]),
                  "x_lhand": np.ones((2, 99), np.float32), "holding_lhand": np.ones(2, bool)}
        blur = quality.mean_blur(dataset.Dataset(arrays))
        # Per-frame means 1, 1, 0 cm: four frames 1 cm off, one on it.
        rms, n = blur[("mug", "pick_up", "right", "", "rhand")]
        self.assertEqual(n, 2)
        self.assertAlmostEqual(rms, np.sqrt(4 * 0.01 ** 2 / 5), places=7)
        self.assertEqual(blur[("mug", "pick_up", "left", "", "lhand")], (0.0, 1))


class TextAndSplitTests(unittest.TestCase):
    def test_prompts(self):
        for verb in interactions.VERBS:
            for ht in interactions.VERBS[verb].hand_types:
                for t, texts in text.all_prompts(verb, ht, "mug").items():
                    for s in texts:
                        self.assertTrue(s[0].isupper() and s[-1] in ".?" and "mug" in s and "  " not in s, s)
        self.assertEqual(text.render(0, "pick_up", "right", "mug", None, None), "Pick up mug with right hand.")
        # "can" as a verb in training (the held-out "Can you ...?" read it as the object "can")
        lift, right = text.VERB_PHRASES["pick_up"][0], text.HAND_PHRASES["right"][0]
        self.assertEqual(text.render(11, "pick_up", "right", "can", lift, right),
                         "You can pick up the can with your right hand.")
        self.assertIn(11, text.TRAIN_TEMPLATES)
        self.assertNotIn(9, text.TRAIN_TEMPLATES)

    def test_splits(self):
        train = [dataset.plan(0, "train", i) for i in range(400)]
        held = [dataset.plan(0, "heldout", i) for i in range(200)]
        for s in train:
            self.assertFalse(any(s["heldout"]))
            self.assertNotIn(s["template"], text.HELDOUT_TEMPLATES)
            self.assertNotIn(s["size"], objects.HELDOUT_SIZES)
            self.assertNotEqual(s["category"], dataset.HELDOUT_CATEGORY)
        self.assertTrue(all(any(s["heldout"]) for s in held))
        flags = np.array([s["heldout"] for s in held])
        self.assertTrue(flags.any(0).all(), "each held-out factor occurs")
        self.assertEqual(len({s["verb"] for s in train}), len(interactions.VERBS))


class StorageTests(unittest.TestCase):
    def test_pack_save_load(self):
        lib = _lib()
        specs = [dataset.Spec(category=c, size=sz, verb=v, hand_type=ht, name=objects.CATALOGUE[c].synonyms[0],
                              first="left", text=f"{v} {c}", template=1, heldout=(False, False, False), seed=5 + k)
                 for k, (c, sz, v, ht) in enumerate(CASES[:4])]
        results = [(s,) + dataset.generate_one(lib, s) for s in specs]
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "train.npz")
            dataset.save(path, dataset.pack(results), dataset.meta(0, "train", 4, lib.hands, _STATE["path"],
                                                                   np.float16))
            data = dataset.load(path)
        self.assertEqual(len(data), 4)
        for k, (spec, seq, contact) in enumerate(results):
            item = data.item(k)
            self.assertEqual(item["x_lhand"].shape, (150, 99))
            self.assertEqual(item["x_obj"].shape, (150, 10))
            self.assertEqual(item["nframes"], seq.length)
            self.assertEqual((item["is_lhand"], item["is_rhand"]), (int("left" in seq.rot), int("right" in seq.rot)))
            for side, key in (("left", "x_lhand"), ("right", "x_rhand")):
                if side in seq.rot:
                    np.testing.assert_allclose(item[key][:seq.length], seq.x_hand[side], atol=2e-3)
                    self.assertEqual(np.abs(item[key][seq.length:]).max(), 0.0)
                else:
                    self.assertEqual(np.abs(item[key]).max(), 0.0)
            union = np.any([contact[s] for s in contact], axis=0)
            np.testing.assert_array_equal(item["cov_map"] > 0, union)
            self.assertEqual(item["obj_pc"].shape, (1024, 3))
            verts, faces, part = data.object_mesh(item["object_index"])
            self.assertEqual(len(verts), len(objects.make(spec["category"], spec["size"]).vertices))
        self.assertEqual(data.meta["object_rotation"], "direct")


if __name__ == "__main__":
    unittest.main()
