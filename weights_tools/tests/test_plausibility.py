"""Tests of the plausibility evaluation (weights_tools/evaluate/plausibility.py, its prompts,
the foreign meshes and evaluate_plausibility.py's output checks): each rule on hand-made
cases that it must get right and wrong, the mesh signed distance against exact ones, the
prompt set against the generator's templates, the foreign meshes' recorded placements,
and the generator's own sequences passing their verb's signature.

Run:  /usr/bin/python3 -m unittest weights_tools/tests/test_plausibility.py     (~20 s)
Needs the open hand (as test_synth.py) for the generator's sequences.
"""

import os
import sys
import tempfile
import types
import unittest

import numpy as np
import torch

torch.set_num_threads(1)
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

import evaluate_plausibility  # noqa: E402
from evaluate import foreign_meshes, plausibility as rules, plausibility_prompts  # noqa: E402
from synth import dataset, hand, objects, text  # noqa: E402
import test_synth  # noqa: E402  (its hand and in-memory grasp library)

BOX = objects.make("box", 0)  # 10 x 5.5 x 7 cm, its base on z = 0 at rest
FRAMES = 30


def _path(obj_t, obj_rot=None, angle=None):
    """The object's pose per frame, as score_posed reads a sequence."""
    obj_t = np.asarray(obj_t, dtype=np.float64)
    n = len(obj_t)
    return types.SimpleNamespace(length=n, obj_t=obj_t, obj_rot=np.tile(np.eye(3), (n, 1, 1)) if obj_rot is None
                                 else obj_rot, angle=np.zeros(n) if angle is None else np.asarray(angle))


def _hand(tips_at, frames=FRAMES):
    """A hand whose vertices are its 21 joints, all far from the object but the fingertips
    ``tips_at`` {tip index 0..4: world point [3] or [frames, 3]}."""
    joints = np.tile([0.0, -0.4, 0.1], (frames, 21, 1))
    for k, p in tips_at.items():
        joints[:, 16 + k] = p
    return joints.copy(), joints


def _about_x(degrees):
    return hand.rotation(np.array([1.0, 0, 0]), np.radians(degrees))


class SupportAndGrip(unittest.TestCase):
    lifted = np.tile([0.0, 0.0, 0.12], (FRAMES, 1))
    top = 0.12 + BOX.params["z"] + 0.002  # 2 mm above the lifted box's top face

    def test_lifted_object_without_hands_floats(self):
        row = rules.score_posed(_path(self.lifted), rules.synth_shape(BOX), {})
        self.assertTrue(row["frames"]["off_support"].all())
        self.assertTrue(row["frames"]["floating"].all())

    def test_three_fingertips_on_the_surface_grip(self):
        tips = {k: [x, 0.0, self.top] for k, x in zip((0, 1, 2), (-0.02, 0.0, 0.02))}
        row = rules.score_posed(_path(self.lifted), rules.synth_shape(BOX), {"right": _hand(tips)})
        self.assertTrue(row["frames"]["gripped"].all())
        self.assertFalse(row["frames"]["floating"].any())
        self.assertEqual(float(row["frames"]["penetration"].max()), 0.0)

    def test_thumb_and_one_finger_grip_two_fingers_do_not(self):
        shape = rules.synth_shape(BOX)
        thumb = {rules.THUMB: [0.0, 0.0, self.top], 0: [0.02, 0.0, self.top]}
        two = {0: [0.0, 0.0, self.top], 1: [0.02, 0.0, self.top]}
        far = {k: [0.0, 0.0, self.top + 0.02] for k in range(5)}  # 2 cm above: beyond GRIP_DIST
        self.assertTrue(rules.score_posed(_path(self.lifted), shape, {"left": _hand(thumb)})["frames"]["gripped"].all())
        self.assertFalse(rules.score_posed(_path(self.lifted), shape, {"left": _hand(two)})["frames"]["gripped"].any())
        self.assertFalse(rules.score_posed(_path(self.lifted), shape, {"left": _hand(far)})["frames"]["gripped"].any())

    def test_fingertips_inside_grip_and_penetrate(self):
        inside = {k: [x, 0.0, self.top - 0.006] for k, x in zip((0, 1, 2), (-0.02, 0.0, 0.02))}  # 4 mm deep
        row = rules.score_posed(_path(self.lifted), rules.synth_shape(BOX), {"right": _hand(inside)})
        self.assertTrue(row["frames"]["gripped"].all())
        self.assertAlmostEqual(float(row["frames"]["penetration"].max()), 0.004, places=4)

    def test_sunk_object_is_below_support(self):
        sunk = rules.score_posed(_path(np.tile([0.0, 0.0, -0.02], (FRAMES, 1))), rules.synth_shape(BOX), {})
        self.assertTrue(sunk["frames"]["below_support"].all())
        self.assertFalse(sunk["frames"]["floating"].any())
        resting = rules.score_posed(_path(np.tile([0.0, 0.0, 0.003], (FRAMES, 1))), rules.synth_shape(BOX), {})
        self.assertFalse(resting["frames"]["below_support"].any() or resting["frames"]["off_support"].any())


class VerbSignatures(unittest.TestCase):
    shape = rules.synth_shape(objects.make("bottle", 3))

    def _tilted(self, degrees):
        s = np.linspace(0, 1, FRAMES)
        rot = np.stack([_about_x(degrees * v) for v in s])
        return rules.score_posed(_path(np.tile([0.0, 0.0, 0.15], (FRAMES, 1)), rot), self.shape, {})

    def test_tilt_of_90_degrees_pours_20_does_not(self):
        self.assertAlmostEqual(self._tilted(90)["tilt_deg"], 90, places=6)
        self.assertTrue(self._tilted(90)["signature"]["pour"])
        self.assertFalse(self._tilted(20)["signature"]["pour"])

    def test_shake_with_four_reversals_passes_a_smooth_lift_does_not(self):
        t = np.arange(60) / rules.FPS
        shake = np.stack([0.03 * np.sin(2 * np.pi * 2.0 * t), np.zeros_like(t), np.full_like(t, 0.15)], 1)  # 2 Hz, 1 s
        row = rules.score_posed(_path(shake[:32]), self.shape, {})  # a little over 2 periods: 4 reversals
        self.assertEqual(row["reversals"], 4)
        self.assertTrue(row["signature"]["shake"])
        s = np.linspace(0, 1, 60)
        lift = np.stack([np.zeros(60), np.zeros(60), 0.15 * s ** 3 * (10 - 15 * s + 6 * s * s)], 1)
        row = rules.score_posed(_path(lift), self.shape, {})
        self.assertEqual(row["reversals"], 0)
        self.assertFalse(row["signature"]["shake"])

    def test_lid_at_0_6_rad_opens_only_an_articulated_object(self):
        angle = np.linspace(0, 0.6, FRAMES)
        lidbox = objects.make("lidbox", 0)
        pose = _path(np.tile(lidbox.rest_translation, (FRAMES, 1)), np.tile(lidbox.rest_rotation, (FRAMES, 1, 1)),
                     angle)
        row = rules.score_posed(pose, rules.synth_shape(lidbox), {})
        self.assertAlmostEqual(row["lid_rad"], 0.6)
        self.assertTrue(row["signature"]["open"])
        self.assertFalse(rules.score_posed(_path(np.zeros((FRAMES, 3)), angle=angle), rules.synth_shape(BOX),
                                           {})["signature"]["open"])

    def test_pass_changes_hands_one_hand_throughout_does_not(self):
        top = 0.12 + BOX.params["z"] + 0.002
        on = np.tile([0.0, 0.0, top], (FRAMES, 1))
        off = np.tile([0.0, -0.4, 0.1], (FRAMES, 1))
        first, second = on.copy(), on.copy()
        first[15:], second[:10] = off[15:], off[:10]  # the left grips 0-14, the right 10-29: both 10-14
        grip = lambda p: _hand({0: p, 1: p + [0.02, 0, 0], 2: p - [0.02, 0, 0]})  # noqa: E731
        lifted = _path(np.tile([0.0, 0.0, 0.12], (FRAMES, 1)))
        row = rules.score_posed(lifted, rules.synth_shape(BOX), {"left": grip(first), "right": grip(second)})
        self.assertTrue(row["signature"]["pass"])
        self.assertFalse(row["frames"]["floating"].any())
        row = rules.score_posed(lifted, rules.synth_shape(BOX), {"left": grip(on), "right": grip(off)})
        self.assertFalse(row["signature"]["pass"])

    def test_pick_up_put_down_drink_inspect_hand_over(self):
        s = np.linspace(0, 1, FRAMES)
        up = np.stack([np.zeros(FRAMES), 0.2 * s, 0.15 * s], 1)
        top = lambda z: {k: np.c_[np.full(FRAMES, x), 0.2 * s, z + 0.15 * s]  # noqa: E731
                         for k, x in zip((0, 1, 2), (-0.02, 0.0, 0.02))}
        held = {"right": _hand(top(BOX.params["z"] + 0.002))}
        row = rules.score_posed(_path(up), rules.synth_shape(BOX), held)
        self.assertTrue(row["signature"]["pick_up"] and row["signature"]["hand_over"])
        self.assertFalse(row["signature"]["put_down"])
        self.assertFalse(rules.score_posed(_path(up), rules.synth_shape(BOX), {})["signature"]["pick_up"])  # not held
        down = rules.score_posed(_path(up[::-1]), rules.synth_shape(BOX), {})
        self.assertTrue(down["signature"]["put_down"])
        rot = np.stack([_about_x(-45 * v) for v in s])
        self.assertTrue(rules.score_posed(_path(up, rot), self.shape, {})["signature"]["drink"])
        self.assertFalse(rules.score_posed(_path(up), self.shape, {})["signature"]["drink"])
        turn = np.stack([hand.rotation(np.array([0, 0, 1.0]), np.radians(40 * v)) for v in s])
        self.assertTrue(rules.score_posed(_path(up, turn), self.shape, {})["signature"]["inspect"])
        self.assertFalse(rules.score_posed(_path(up), self.shape, {})["signature"]["inspect"])

    def test_multimodality_distances(self):
        a = rules.score_posed(_path(np.zeros((FRAMES, 3))), self.shape, {"right": _hand({})})
        b = rules.score_posed(_path(np.tile([0.03, 0.04, 0.0], (2 * FRAMES, 1))), self.shape,
                              {"right": _hand({}, 2 * FRAMES)})
        d_obj, d_wrist = rules.path_distances(a, b)
        self.assertAlmostEqual(d_obj, 0.05)
        self.assertAlmostEqual(d_wrist, 0.0)


class MeshSignedDistance(unittest.TestCase):
    def test_cube_is_exact(self):
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * 0.05
        quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
        p = np.random.default_rng(0).uniform(-0.09, 0.09, (2000, 3))
        q = np.abs(p) - 0.05
        exact = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0)
        np.testing.assert_allclose(rules.MeshDistance(corners, faces)(p), exact, atol=1e-12)
        cut = rules.MeshDistance(corners, faces)(p, cutoff=0.01)
        near = np.abs(exact) < 0.01
        np.testing.assert_allclose(cut[near], exact[near], atol=1e-12)
        self.assertTrue((cut[~near & (exact > 0)] >= 0.01 - 1e-12).all() and (cut <= exact + 1e-12).all())

    def test_generator_objects_match_their_exact_distance(self):
        rng = np.random.default_rng(1)
        for obj, angle in ((objects.make("bottle", 0), 0.0), (objects.make("lidbox", 0), 0.8)):
            p = rng.uniform(obj.vertices.min(0) - 0.02, obj.vertices.max(0) + 0.02, (1500, 3))
            d = rules.MeshDistance(obj.vertices, obj.faces, obj.part == 1)(p, angle)
            np.testing.assert_allclose(d, obj.sdf(p, angle), atol=3e-4)  # the mesh is a tessellation


class Prompts(unittest.TestCase):
    def test_every_verb_and_allowed_hand_type_with_an_object_that_affords_it(self):
        from synth import interactions
        names = {n: c for c, cat in objects.CATALOGUE.items() for n in cat.synonyms}
        seen = {(p.verb, p.hand_type) for p in plausibility_prompts.PROMPTS}
        for verb, spec in interactions.VERBS.items():
            self.assertTrue({(verb, h) for h in spec.hand_types} <= seen, verb)
            self.assertGreaterEqual(sum(p.verb == verb for p in plausibility_prompts.PROMPTS), 3)
        for p in plausibility_prompts.PROMPTS:
            self.assertIn(p.hand_type, interactions.VERBS[p.verb].hand_types, p.text)
            self.assertIn(p.verb, objects.CATALOGUE[names[p.object]].verbs, p.text)
        meshes = {m.name for m in foreign_meshes.build()}
        self.assertGreaterEqual(len(meshes), 5)
        self.assertTrue({f.mesh for f in plausibility_prompts.FOREIGN} <= meshes)

    def test_no_prompt_is_a_template_rendering(self):
        names = sorted({n for c in objects.CATALOGUE.values() for n in c.synonyms} | {"bar", "ring", "stone"})
        ours = [p.text for p in plausibility_prompts.PROMPTS + plausibility_prompts.FOREIGN]
        rendered = set()
        for verb in text.VERB_PHRASES:
            for hand_type in ("right", "left", "both"):
                for name in names:
                    for first in ("right", "left"):
                        for texts in text.all_prompts(verb, hand_type, name, first).values():
                            rendered.update(t.lower() for t in texts)
        frames = [f.split("{")[0] for f, _ in text.TEMPLATES[1:] if not f.startswith("{")]  # their literal openings
        for prompt in ours:
            low = prompt.lower()
            self.assertNotIn(low, rendered, prompt)
            self.assertFalse(any(low.startswith(f.lower()) for f in frames), prompt)
            for verb, phrases in text.VERB_PHRASES.items():
                for phrase in (p for pair in phrases for p in pair):
                    for name in names:
                        for article in ("the ", "a ", ""):
                            for a, b in (("left", "right"), ("right", "left")):
                                self.assertNotIn(phrase.format(o=article + name, a=a, b=b).lower(), low, prompt)


class ForeignMeshes(unittest.TestCase):
    def test_recorded_transforms_map_the_raw_files_onto_the_twins(self):
        with tempfile.TemporaryDirectory() as tmp:
            for mesh in foreign_meshes.build():
                raw, twin = foreign_meshes.write(mesh, tmp)
                v_raw, f_raw, _ = foreign_meshes.read_mesh(raw)
                v_twin, f_twin, _ = foreign_meshes.read_mesh(twin)
                self.assertTrue((f_raw == mesh.faces).all() and (f_twin == mesh.faces).all(), mesh.name)
                scale, rot, translation = foreign_meshes.transform(mesh)
                np.testing.assert_allclose(np.linalg.det(rot), 1.0)
                placed = scale * v_raw.astype(np.float64) @ rot.T + translation
                np.testing.assert_allclose(placed, v_twin, atol=1e-6, err_msg=mesh.name)
                self.assertAlmostEqual(float(v_twin[:, 2].min()), 0.0, places=6)
                lo, hi = v_twin.min(0), v_twin.max(0)
                np.testing.assert_allclose((lo + hi)[:2] / 2, 0.0, atol=1e-6)
                self.assertTrue(0.03 <= (hi - lo).max() <= 0.6, mesh.name)  # a graspable size
                self.assertTrue(objects.check_closed(mesh.faces)[0], mesh.name)
                a, b, c = (v_twin.astype(np.float64)[mesh.faces[:, k]] for k in range(3))
                self.assertGreater(np.einsum("ij,ij->i", a, np.cross(b, c)).sum(), 0, mesh.name)  # outward
                up = rot.T @ [0, 0, 1.0]  # the file's up axis
                self.assertEqual(mesh.up, {(0, 1, 0): "+y", (0, 0, -1): "-z", (1, 0, 0): "+x",
                                           (0, 0, 1): "+z"}[tuple(np.rint(up).astype(int))])

    def test_raw_files_differ_from_their_twins(self):
        for mesh in foreign_meshes.build():
            self.assertGreater(np.abs(mesh.raw.astype(np.float64) - mesh.twin).max(), 0.01, mesh.name)


class OutputChecks(unittest.TestCase):
    def _generation(self, frames=4):
        x_obj = np.zeros((frames, 10))
        x_obj[:, 3], x_obj[:, 7] = 1.0, 1.0  # rot6d of the identity
        return {"prompt": "x", "hand_type": "right", "object_name": "box", "frames": frames, "fps": 30,
                "object": {"params": x_obj.tolist()},
                "right": {"params": np.zeros((frames, 99)).tolist(), "joints": np.zeros((frames, 21, 3)).tolist()},
                "contact": {"points": np.zeros((8, 3)).tolist()}}

    def test_well_formed_passes(self):
        self.assertEqual(evaluate_plausibility.check_generation(self._generation()), [])
        gen = self._generation()
        gen["object"]["placement"] = {"scale": 0.01, "rotation": foreign_meshes.UP["+y"].ravel().tolist(),
                                      "translation": [0, 0, 0.1], "notice": "placed"}
        self.assertEqual(evaluate_plausibility.check_generation(gen), [])

    def test_nan_missing_keys_and_bad_shapes_fail(self):
        gen = self._generation()
        gen["right"]["joints"][2][5][1] = float("nan")
        self.assertIn("NaN", " ".join(evaluate_plausibility.check_generation(gen)))
        gen = self._generation()
        del gen["object"]
        self.assertTrue(evaluate_plausibility.check_generation(gen))
        gen = self._generation()
        gen["right"]["params"] = gen["right"]["params"][:3]
        self.assertIn("shape", " ".join(evaluate_plausibility.check_generation(gen)))
        gen = self._generation()
        gen["hand_type"] = "both"
        self.assertTrue(evaluate_plausibility.check_generation(gen))
        gen = self._generation()
        gen["object"]["placement"] = {"scale": 1.0, "rotation": (2 * np.eye(3)).ravel().tolist(),
                                      "translation": [0, 0, 0]}
        self.assertIn("not a rotation", " ".join(evaluate_plausibility.check_generation(gen)))


class GeneratorPasses(unittest.TestCase):
    """The generator's sequences pass their verb's signature, with no floating frame."""

    def test_generated_sequences(self):
        lib = test_synth._lib()
        for k, (category, size, verb, hand_type) in enumerate((("cylinder", 1, "pick_up", "right"),
                                                              ("ball", 1, "pass", "both"),
                                                              ("phone", 0, "shake", "left"))):
            spec = dataset.Spec(category=category, size=size, verb=verb, hand_type=hand_type, name=category,
                                first="left", text="", template=1, heldout=(False, False, False), seed=100 + k)
            seq, _ = dataset.generate_one(lib, spec)
            row = rules.score(seq, rules.synth_shape(objects.make(category, size)), lib.hands)
            self.assertTrue(row["signature"][verb], verb)
            self.assertFalse(row["frames"]["floating"].any(), verb)
            self.assertFalse(row["frames"]["below_support"].any(), verb)
            self.assertLess(float(row["frames"]["penetration"].max()), 0.005, verb)


if __name__ == "__main__":
    unittest.main()
