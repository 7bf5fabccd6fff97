"""Tests of the evaluation (weights_tools/evaluate): metrics on hand-made cases, decoding,
the text stages' loader, the motion classifier on a tiny generated split, and the
ground-truth rows of the table on sequences from the generator.

Run:  /usr/bin/python3 -m unittest weights_tools/tests/test_evaluate.py     (~30-60 s)
Needs the open hand (as test_synth.py) and, for the text test, CLIP's vocabulary.
"""

import json
import math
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

import random_model  # noqa: E402
import t2h_gguf  # noqa: E402
from evaluate import classifier, denoising, handover, motion, physical, table, text_metrics  # noqa: E402
from reference.diffusion import Schedule  # noqa: E402
from reference import pipeline  # noqa: E402
from reference.clip_text import CLIPTextTower  # noqa: E402
from reference.cvae import LengthCVAE  # noqa: E402
from stages import clip as clip_stage, cvae as cvae_stage  # noqa: E402
from synth import dataset, hand, interactions, objects  # noqa: E402
import test_synth  # noqa: E402  (its hand and in-memory grasp library)
from test_synth import _hands  # noqa: E402

_SEQUENCES = {}


def _generated(verbs, hand_types, seeds, objs=(("cylinder", 1), ("box", 0))):
    """(spec, Sequence, contacts) for every combination, from the generator (memoised)."""
    lib = test_synth._lib()
    out = []
    for v in verbs:
        for ht in hand_types:
            for cat, size in objs:
                for s in seeds:
                    key = (v, ht, cat, size, s)
                    if key not in _SEQUENCES:
                        spec = dataset.Spec(category=cat, size=size, verb=v, hand_type=ht,
                                            name=objects.CATALOGUE[cat].synonyms[0], first="right",
                                            text=f"{v} {cat} {ht}", template=1, heldout=(False, False, False),
                                            seed=1000 * s + len(out))
                        _SEQUENCES[key] = (spec,) + dataset.generate_one(lib, spec)
                    out.append(_SEQUENCES[key])
    return out


def _split(results, directory, name):
    """A stored split of generator results (as generate_dataset.py writes it), loaded back."""
    path = os.path.join(directory, name)
    info = dataset.meta(0, "train", len(results), _hands(), test_synth._STATE["path"], np.float16)
    dataset.save(path, dataset.pack(results), info)
    return path, dataset.load(path)


def _still(obj, hand_rot, wrist, frames=4, obj_rot=np.eye(3), obj_t=np.zeros(3)):
    """A Sequence of ``frames`` identical frames: the right hand and the object at rest."""
    return interactions.Sequence("pick_up", "right", obj.category, obj.size, frames,
                                 np.tile(obj_rot, (frames, 1, 1)), np.tile(obj_t, (frames, 1)), np.zeros(frames),
                                 {"right": np.tile(hand_rot, (frames, 1, 1, 1))},
                                 {"right": np.tile(wrist, (frames, 1))}, {}, {})


def _cube(centre, side, rot):
    """A closed, outward-wound cube mesh (vertices [8, 3], faces [12, 3])."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * side / 2
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    return corners @ rot.T + centre, faces


def _mesh_volume(vertices, faces):
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6)


class PhysicalTests(unittest.TestCase):
    def setUp(self):
        self.hands = _hands()
        h = self.hands["right"]
        # The open hand pointing straight down (fingers along -z), every joint at rest.
        down = np.array([0.0, 0.0, -1.0])
        axis = np.cross(h.forward_dir, down)
        angle = np.arccos(np.clip(h.forward_dir @ down, -1, 1))
        self.rot = np.tile(np.eye(3), (16, 1, 1))
        self.rot[0] = hand.axis_angle_to_rotmat(axis / np.linalg.norm(axis) * angle)
        verts, _ = h.forward(self.rot[None], np.zeros((1, 3)))
        self.lowest = verts[0, verts[0, :, 2].argmin()]  # the middle fingertip, for wrist 0
        self.box = objects.make("box", 7)  # 18 x 8.5 x 15 cm, top at z = 0.15
        # Object and hand moved together by one rigid pose: the metrics see the object frame.
        self.pose = (hand.axis_angle_to_rotmat(np.array([0.3, -0.2, 0.9])), np.array([0.1, -0.2, 0.05]))

    def _seq(self, depth):
        """The hand's lowest point ``depth`` below the centre of the box's top (negative: above)."""
        r, t = self.pose
        wrist_local = np.array([0.0, 0.0, self.box.params["z"] - depth]) - self.lowest
        rot = self.rot.copy()
        rot[0] = r @ rot[0]
        return _still(self.box, rot, r @ wrist_local + t, obj_rot=r, obj_t=t)

    def _points(self):
        pts, _, top = dataset.object_points(self.box)
        return pts, top

    def test_hand_one_centimetre_inside_a_box(self):
        f = physical.sequence_frames(self._seq(0.010), self.box, self.hands, *self._points())
        np.testing.assert_allclose(f["penetration"], 0.010, atol=2e-5)
        self.assertTrue((f["volume"] > 0).all())
        self.assertFalse(f["must_hold"].any())       # the object does not move
        self.assertFalse(f["realistic"].any())       # 10 mm > 5 mm
        row = physical.summarize([f])
        self.assertAlmostEqual(row["penetration_mean_mm"], 10.0, delta=0.02)
        self.assertAlmostEqual(row["penetration_max_mm"], 10.0, delta=0.02)
        self.assertEqual(row["realism"], 0.0)

    def test_hand_off_the_object(self):
        f = physical.sequence_frames(self._seq(-0.05), self.box, self.hands, *self._points())
        self.assertEqual(f["penetration"].max(), 0.0)
        self.assertEqual(f["volume"].max(), 0.0)
        self.assertEqual(f["tips"].max(), 0)
        self.assertFalse(f["contact"].any())
        self.assertTrue(f["realistic"].all())  # still and not inside: nothing to hold
        # Touching from above (1 mm over the top): one fingertip within 5 mm, not a hold.
        f = physical.sequence_frames(self._seq(-0.001), self.box, self.hands, *self._points())
        self.assertEqual(f["penetration"].max(), 0.0)
        self.assertGreaterEqual(f["tips"].min(), 1)
        self.assertFalse(f["contact"].any())

    def _moving(self, depth, speed):
        """_seq(depth) with the object alone sliding along its own x axis at ``speed`` m/s
        (the hand stays over its top)."""
        seq = self._seq(depth)
        seq.obj_t = seq.obj_t + np.arange(seq.length)[:, None] * (speed / 30) * self.pose[0][:, 0]
        return seq

    def test_where_realism_is_lost(self):
        def lost(seq):
            f = physical.sequence_frames(seq, self.box, self.hands, *self._points())
            row = physical.summarize([f])
            self.assertAlmostEqual(sum(v for k, v in row["lost"].items() if k != "slow"), 1 - row["realism"])
            return row["lost"]
        self.assertEqual(lost(self._seq(0.010)), {"deep": 1.0, "inside": 0.0, "touching": 0.0, "near": 0.0,
                                                  "far": 0.0, "slow": 0.0})  # at rest, 1 cm inside
        # 7 mm over the sliding box's top: must hold, no grip, the hand near; 4 cm/s is slow.
        self.assertEqual(lost(self._moving(-0.007, 0.04)), {"deep": 0.0, "inside": 0.0, "touching": 0.0,
                                                            "near": 1.0, "far": 0.0, "slow": 1.0})
        self.assertEqual(lost(self._moving(-0.05, 0.10)), {"deep": 0.0, "inside": 0.0, "touching": 0.0, "near": 0.0,
                                                           "far": 1.0, "slow": 0.0})
        self.assertEqual(lost(self._moving(-0.002, 0.10))["touching"], 1.0)  # one fingertip on it is no grip
        self.assertEqual(lost(self._moving(0.003, 0.10))["inside"], 1.0)     # 3 mm in: not deep, no grip

    def test_mesh_interior_and_intersection_volume(self):
        h = self.hands["right"]
        verts, _ = h.forward(self.rot[None], np.zeros((1, 3)))
        lo, spacing = verts[0].min(0), 0.0015
        shape = (np.floor((verts[0].max(0) - lo) / spacing) + 1).astype(int)
        inside = physical.mesh_interior(verts[0], h.faces, lo, spacing, shape)
        self.assertAlmostEqual(inside.sum() * spacing ** 3 / _mesh_volume(verts[0], h.faces), 1.0, delta=0.03)
        # A 2 cm cube (turned about z) half sunk into the box's top: 2 x 2 x 1 cm = 4 cm3.
        top = self.box.params["z"]
        r = hand.axis_angle_to_rotmat(np.array([0.0, 0.0, 0.4]))
        cube, faces = _cube(np.array([0.0, 0.0, top]), 0.02, r)
        vol = physical.intersection_volume(cube, faces, self.box, np.eye(3), np.zeros(3), 0.0)
        self.assertAlmostEqual(vol * 1e6, 4.0, delta=0.25)
        above = cube + [0, 0, 0.03]
        self.assertEqual(physical.intersection_volume(above, faces, self.box, np.eye(3), np.zeros(3), 0.0), 0.0)

    def test_jerk_of_a_cubic(self):
        fps, a = 30, np.array([0.3, -1.2, 0.5])
        t = np.arange(40) / fps
        x = (t[:, None] ** 3 * a + t[:, None] * [0.1, 0, 0] + 0.2)[:, None]  # [L, 1, 3]
        np.testing.assert_allclose(physical.jerk(x, fps), 6 * np.linalg.norm(a), rtol=1e-6)
        self.assertEqual(len(physical.jerk(x[:3], fps)), 0)

    def test_must_hold_and_realism_rule(self):
        fps, t = 30, np.arange(10) / 30
        moving = np.zeros((10, 2, 3))
        moving[..., 0] = 0.05 * t[:, None]  # 5 cm/s
        self.assertTrue(physical.must_hold(physical.object_speed(moving, fps)).all())
        self.assertFalse(physical.must_hold(physical.object_speed(moving / 5, fps)).any())  # 1 cm/s
        depth = [0.001, 0.006, 0.001, 0.001, 0.0049, 0.0]
        tips = [0, 5, 2, 3, 4, 0]
        hold = [False, False, True, True, True, False]
        np.testing.assert_array_equal(physical.frame_realism(depth, tips, hold), [True, False, False, True, True, True])


class HandoverTests(unittest.TestCase):
    def test_the_generators_pass_is_a_hand_over_the_named_way(self):
        hands = _hands()
        (spec, seq, _), = _generated(["pass"], ["both"], [0], objs=(("box", 0),))  # the right hand first
        obj = objects.make("box", 0)
        row = handover.read(seq, obj, hands, "right")
        self.assertTrue(row["handed_over"], row["timeline"])
        self.assertTrue(row["named_way"])
        self.assertGreater(row["way_m"], 0.1)  # about 14 cm towards the left hand, and more from the right's side
        self.assertEqual(len(row["timeline"]), seq.length)
        self.assertIn("R", row["timeline"])
        self.assertLess(row["timeline"].index("R"), row["timeline"].index("L"))
        wrong = handover.read(seq, obj, hands, "left")  # read as a pass from the left hand: neither holds
        self.assertFalse(wrong["handed_over"] or wrong["named_way"])
        self.assertAlmostEqual(wrong["way_m"], -row["way_m"])
        (_, lift, _), = _generated(["pick_up"], ["both"], [0], objs=(("box", 0),))
        self.assertFalse(handover.read(lift, obj, hands, "right")["handed_over"])  # both hands hold together
        self.assertEqual(handover.summarize([row, wrong]), {"sequences": 2, "named_way": 1, "handed_over": 1})
        prompts = handover.directed_passes()
        self.assertEqual(len(prompts), 2 * len(handover.PASSED))
        self.assertIn(("Pass the mug from the left hand to the right hand.", "mug", "mug", "left"), prompts)


class MotionTests(unittest.TestCase):
    def test_decoding_matches_the_generator(self):
        hands = _hands()
        results = _generated(["pick_up"], ["both"], [0])
        with tempfile.TemporaryDirectory() as tmp:
            _, data = _split(results, tmp, "train.npz")
        for i, (_, seq, _) in enumerate(results):
            got = motion.from_dataset(data, i, hands)
            self.assertEqual((got.verb, got.category, got.length), (seq.verb, seq.category, seq.length))
            np.testing.assert_allclose(got.obj_rot, seq.obj_rot, atol=2e-3)
            np.testing.assert_allclose(got.obj_t, seq.obj_t, atol=5e-4)
            for side in seq.rot:
                np.testing.assert_allclose(got.rot[side], seq.rot[side], atol=3e-3)
                np.testing.assert_allclose(got.wrist[side], seq.wrist[side], atol=5e-4)
                np.testing.assert_array_equal(got.holding[side], seq.holding[side])

    def test_generation_json(self):
        """The CLI's JSON layout (object_name, transpose convention, joint check)."""
        hands = _hands()
        (spec, seq, _), = _generated(["shake"], ["right"], [0], objs=(("cylinder", 1),))
        with tempfile.TemporaryDirectory() as tmp:
            _, data = _split([(spec, seq, {})], tmp, "train.npz")
            _, joints = hands["right"].forward(seq.rot["right"], seq.wrist["right"], vertices=np.zeros(0, dtype=int))
            x_obj = seq.x_obj.copy()
            x_obj[:, 3:9] = hand.rotmat_to_rot6d(np.swapaxes(seq.obj_rot, 1, 2)).reshape(-1, 6)  # p' = R^T p + t
            body = {"params": seq.x_hand["right"].tolist(), "coarse": seq.x_hand["right"].tolist(),
                    "joints": joints.tolist()}
            path = os.path.join(tmp, "g.json")
            with open(path, "w") as f:
                f.write('{"hand_type": "right", "object_name": "cylinder", "frames": %d, "object": {"params": %s}, '
                        '"right": %s}' % (seq.length, json.dumps(x_obj[:, :9].tolist()), json.dumps(body)))
            gen = motion.read_generation(path)
        self.assertEqual(gen["object_name"], "cylinder")
        got = motion.from_generation(gen, hands, "transpose", motion.labels(data, 0))
        np.testing.assert_allclose(got.obj_rot, seq.obj_rot, atol=1e-9)
        np.testing.assert_array_equal(got.angle, 0.0)
        gen["right"]["joints"] = (joints + 1e-3).tolist()
        with self.assertRaises(AssertionError):
            motion.from_generation(gen, hands, "transpose", motion.labels(data, 0))
        motion.from_generation(gen, hands, "transpose", motion.labels(data, 0), key="coarse")  # no joints to check


class TextTests(unittest.TestCase):
    def test_category_names(self):
        self.assertEqual(text_metrics.category_of("coffee mug"), "mug")
        self.assertEqual(text_metrics.category_of("box with a lid"), "lidbox")
        self.assertEqual(text_metrics.category_of("hammer_3"), "hammer")
        self.assertIsNone(text_metrics.category_of("teapot"))
        self.assertIsNone(text_metrics.category_of("hammer_x"))

    def test_text_row(self):
        data = types.SimpleNamespace(a={"hand_type": np.array(["right", "right", "both"]),
                                        "category": np.array(["mug", "mug", "can"]),
                                        "length": np.array([50, 50, 80], dtype=np.int16)})
        row = table.text_row(data, [("right", "mug", 50), ("left", "cup", 40), ("both", "teapot", 100)],
                             ["mug", "cup", "teapot"])
        self.assertAlmostEqual(row["hand_type_accuracy"], 2 / 3)
        self.assertAlmostEqual(row["object_lookup_accuracy"], 2 / 3)
        self.assertEqual(row["object_lookup_accuracy_catalogued"], 1.0)  # no "can" in the catalogue
        self.assertAlmostEqual(row["length_error_frames"], 10.0)
        self.assertAlmostEqual(row["length_error_relative"], (0 + 0.2 + 0.25) / 3)

    def test_text_stages_from_a_weight_file(self):
        if not os.path.isfile(random_model.DEFAULT_VOCAB):
            self.skipTest("CLIP's vocabulary is not installed")
        torch.manual_seed(3)
        clip = CLIPTextTower(width=64, layers=1, heads=1, embed_dim=64).eval()
        length = LengthCVAE(cond_dim=64).eval()
        with torch.no_grad():
            length.decoder.MLP[-2][0].weight.mul_(20)  # spread the lengths
        w = t2h_gguf.Writer(model_kind="test", name="text stages")
        clip_stage.export(w, clip.state_dict())
        tokens, merges = clip_stage.export_tokenizer(w, random_model.DEFAULT_VOCAB)
        cvae_stage.export(w, length.state_dict())
        w.add_strings("text2hoi.objects.names", ["mug", "hammer_3", "teapot"])
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "t.t2h.gguf")
            w.write(path)
            stages = text_metrics.load_text_stages(t2h_gguf.read(path))
        ref = types.SimpleNamespace(tokenizer=stages.tokenizer, clip=clip, token_context=22)
        for k, text in enumerate(["Pick up the mug with your right hand.", "Shake the hammer with both hands."]):
            ht, name, frames = text_metrics.predict(stages, text, seed=k)
            with torch.no_grad():
                c = pipeline.encode_text(ref, text)
                z = torch.from_numpy(pipeline.rng.normal(k, pipeline.rng.LENGTH_LATENT, 0, 64))[None]
                want = min(max(int((length.decode(c, z) * 150).long()), 1), 150)
            self.assertEqual(ht, pipeline.choose_hand_type(ref, c))
            self.assertIn(name, ["mug", "hammer_3", "teapot"])
            self.assertEqual(frames, want)


class ClassifierAndTableTests(unittest.TestCase):
    def test_classifier_learns_and_is_cached(self):
        hands = _hands()
        verbs = ["pick_up", "shake", "inspect"]
        train = _generated(verbs, ["right", "left"], list(range(6)))
        test = _generated(verbs, ["right", "left"], [50, 51])
        settings = dict(classifier.SETTINGS, hidden=32, embed=16, epochs=25, batch=8, lr=1e-2, sequences=len(train))
        with tempfile.TemporaryDirectory() as tmp:
            path, _ = _split(train, tmp, "train.npz")
            model, file = classifier.load_or_train(path, hands, "h", tmp, settings)
            again, file2 = classifier.load_or_train(path, hands, "h", tmp, settings)
            self.assertEqual(file, file2)
            feats = [classifier.features(seq, hands) for _, seq, _ in test]
            labels = [classifier.VERBS.index(spec["verb"]) for spec, _, _ in test]
            types = [classifier.HAND_TYPES.index(spec["hand_type"]) for spec, _, _ in test]
            emb, logits, type_logits = classifier.embed(model, feats)
            np.testing.assert_array_equal(classifier.embed(again, feats)[1], logits)
        self.assertGreaterEqual(classifier.top_k_accuracy(logits, labels, 1), 0.6)  # chance: 1/3
        self.assertGreaterEqual(classifier.top_k_accuracy(type_logits, types, 1), 0.75)  # chance: 1/2
        self.assertLess(classifier.frechet_distance(emb, emb), 1e-6)
        self.assertGreater(classifier.frechet_distance(emb, emb + 1.0), 15.9)  # |shift|^2 = 16

    def test_distribution_metrics(self):
        rng = np.random.default_rng(0)
        x = rng.normal(size=(400, 4))
        mean_chi4 = math.sqrt(2) * math.gamma(2.5) / math.gamma(2)  # E|x - y| = sqrt(2) E chi_4
        self.assertAlmostEqual(classifier.diversity(x, rng), math.sqrt(2) * mean_chi4, delta=0.2)
        y = rng.normal(size=(2000, 4)) * 2
        self.assertAlmostEqual(classifier.frechet_distance(x, y), 4 * (1 + 4 - 2 * 2), delta=0.6)
        self.assertEqual(classifier.multimodality([np.zeros((3, 2)), np.array([[0.0, 0], [3, 4]])]), 2.5)

    def test_ground_truth_rows(self):
        """The table's ground-truth rows on generator sequences: near-perfect by construction."""
        hands = _hands()
        results = _generated(["pick_up", "pour", "shake"], ["right", "both"], [0], objs=(("cylinder", 1),))
        frames = []
        for _, seq, _ in results:
            obj = objects.make(seq.category, seq.size)
            pts, _, top = dataset.object_points(obj)
            frames.append(physical.sequence_frames(seq, obj, hands, pts, top))
            hold = np.any([seq.holding[s] for s in seq.holding], 0)
            self.assertFalse((frames[-1]["must_hold"] & ~hold).any(), "the object moves only while held")
        row = physical.summarize(frames)
        self.assertLessEqual(row["penetration_max_mm"], 2.0)
        self.assertLess(row["penetration_mean_mm"], 0.5)
        self.assertGreater(row["must_hold_share"], 0.2)
        self.assertEqual(row["contact_ratio"], 1.0)
        self.assertEqual(row["realism"], 1.0)
        self.assertLess(row["volume_cm3"], 0.2)
        report = {"model": "m", "weights": "w", "machine": "x", "command": "c", "data": "d", "heldout": 6,
                  "items": 6, "seed": 0, "steps": 1000, "text_agreement": "-", "timing_s": {"total": 1.0},
                  "notes": [], "physical": {"ground_truth": row},
                  "text": {"prompts": 6, "hand_type_accuracy": 1.0, "object_lookup_accuracy": 1.0,
                           "object_lookup_accuracy_catalogued": 1.0, "length_error_frames": 0.0,
                           "length_error_relative": 0.0},
                  "classifier": {"file": "f", "ground_truth": {"accuracy_top3": 1.0, "fid": 0.0}}}
        report["targets"] = table.targets(report)
        text = table.format_table(report)
        self.assertIn("ground truth", text)
        self.assertEqual([t["met"] for t in report["targets"]], [True, True])


class _Copy(torch.nn.Module):
    """x̂0 = x_t / √ᾱ_t: a denoiser that reads its input (and nothing else)."""

    def __init__(self, schedule):
        super().__init__()
        self.schedule = schedule

    def forward(self, x_l, x_r, x_o, condition, t, c_text, *masks):
        scale = self.schedule.alpha_bars[t].sqrt()[:, None, None]
        return x_l / scale, x_r / scale, x_o / scale


class _Mean(torch.nn.Module):
    """x̂0 = a constant motion: a network that ignores x_t."""

    def forward(self, x_l, x_r, x_o, condition, t, c_text, *masks):
        return torch.zeros_like(x_l), torch.full_like(x_r, 0.1), torch.zeros_like(x_o)


class DenoiserTests(unittest.TestCase):
    def test_errors_by_noise_level(self):
        """A network that reads x_t gets exact as t falls (gain 1); one that ignores it stays flat (gain 0)."""
        gen = torch.Generator().manual_seed(3)
        b, frames = 4, 30
        batch = {k: 0.1 * torch.randn(b, frames, n, generator=gen)
                 for k, n in (("x_lhand", 99), ("x_rhand", 99), ("x_obj", 10))}
        valid = torch.arange(frames)[None] < torch.tensor([30, 20, 25, 10])[:, None]
        batch.update(valid=valid, valid_l=valid & torch.tensor([True, False, True, False])[:, None], valid_r=valid,
                     c_text=torch.zeros(b, 8))
        schedule = Schedule()
        copy = denoising.x0_errors(_Copy(schedule), schedule, batch, torch.zeros(b, 4))
        self.assertEqual([r["t"] for r in copy], list(denoising.NOISE_LEVELS))
        for r in copy:
            self.assertAlmostEqual(r["hand_cm"], r["copy_hand_cm"], places=4)
            self.assertAlmostEqual(r["hand_gain"], 1.0, places=3)   # a copy follows x_t fully
        errs = [r["hand_cm"] for r in copy]
        self.assertEqual(errs, sorted(errs))
        self.assertLess(errs[0], 2.0)         # x_0 is x0 within the first step's noise
        self.assertGreater(errs[-1], 300.0)   # x_900 is nearly pure noise (std 1 in metres)
        jitter = [r["hand_jitter_mm"] for r in copy]
        self.assertEqual(jitter, sorted(jitter))
        self.assertGreater(jitter[0], 15.0)   # a copy of x_0 trembles with its noise (0.64 cm per coordinate)
        self.assertLess(jitter[0], 40.0)
        mean = denoising.x0_errors(_Mean(), schedule, batch, torch.zeros(b, 4))
        self.assertEqual(len({round(r["object_cm"], 6) for r in mean}), 1)
        self.assertEqual(len({round(r["hand_rot6d_rms"], 6) for r in mean}), 1)
        self.assertGreater(mean[0]["hand_cm"], 10.0)
        self.assertEqual(len({round(r["hand_jitter_mm"], 6) for r in mean}), 1)
        self.assertEqual({r["hand_gain"] for r in mean}, {0.0})
        smooth = dict(batch, x_lhand=torch.zeros_like(batch["x_lhand"]), x_rhand=torch.full_like(batch["x_rhand"], 0.1))
        exact = denoising.x0_errors(_Mean(), schedule, smooth, torch.zeros(b, 4))[0]  # x̂0 = x0
        self.assertEqual((exact["hand_jitter_mm"], exact["hand_rot6d_jitter"]), (0.0, 0.0))
        lines = denoising.format_rows(mean)
        self.assertEqual(len(lines), 1 + len(denoising.NOISE_LEVELS))


if __name__ == "__main__":
    unittest.main()
