"""Tests of the default model's training code (weights_tools/train).

BPE: deterministic, every corpus word one token, unknown words still encodable, the file
reads back through the reference tokenizer; the training hand layer equals synth/hand.py
(joints and vertices, 1e-6 m); the training loop resumed from a snapshot ends with the same
weights as an uninterrupted run (bit for bit); the losses of each stage are finite on a
tiny batch and the motion losses vanish for a perfect prediction; L_dm over the near pairs
equals the dense masked mean; bfloat16 matmuls apply inside their block only; the refiner's must-hold
frames are those where the object moves faster than 3 cm/s; time warping matches equal
object motions frame by frame and a later motion at the same heights; the refiner's
initialisation standardises the hand's input features and starts from the coarse hand; the
motion stage's hand heads refit are their least-squares fit on the encoder's outputs.

Run:  /usr/bin/python3 -m unittest weights_tools/tests/test_train.py      (~20 s)
"""

import os
import re
import sys
import tempfile
import types
import unittest
from unittest import mock

import numpy as np
import torch

torch.set_num_threads(1)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import t2h_gguf  # noqa: E402
from reference.clip_tokenizer import ClipTokenizer, read_bpe_file  # noqa: E402
from reference.refiner import rot6d_to_rotmat  # noqa: E402
from reference.texthom import TextHOM  # noqa: E402
from synth import hand as handlib  # noqa: E402
from train import bpe, data as datalib, kinematics, loop, motion, refine  # noqa: E402

CORPUS = ["Pick up the mug with your right hand.", "Pass the bottle from the left hand to the right hand.",
          "Using both hands, hand over the ball.", "Shake the knife."]


class BpeTest(unittest.TestCase):
    def test_learn_write_read(self):
        merges = bpe.learn(CORPUS * 3, max_merges=500)
        self.assertEqual(merges, bpe.learn(CORPUS * 3, max_merges=500))
        self.assertLess(len(merges), 500)  # stopped when every word was one token
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "bpe.txt.gz")
            bpe.write(path, merges)
            with open(path, "rb") as f:
                first = f.read()
            bpe.write(path, merges)
            with open(path, "rb") as f:
                self.assertEqual(first, f.read())  # same bytes every run
            tok = ClipTokenizer(*read_bpe_file(path, None))
        self.assertEqual(len(tok.tokens), 512 + len(merges) + 2)
        ids = tok.encode("Pick up the mug with your right hand.")
        self.assertEqual(len(ids), 9)  # 8 words + "." : each a single token
        self.assertEqual(tok.tokens[tok.eot], "<|endoftext|>")
        self.assertEqual(tok.eot, len(tok.tokens) - 1)  # CLIP's rule: end-of-text has the largest id
        unknown = tok.encode("Zebra 42 ünïcode")
        self.assertGreater(len(unknown), 3)  # spelled out in byte tokens

    def test_limit(self):
        self.assertEqual(len(bpe.learn(CORPUS, max_merges=5)), 5)


class KinematicsTest(unittest.TestCase):
    def test_matches_synth_hand(self):
        try:
            path = handlib.default_hand_path()
        except (OSError, SystemExit) as e:
            raise unittest.SkipTest(f"no hand model: {e}")
        file = t2h_gguf.read(path)
        hands = handlib.load_hands(path)
        g = torch.Generator().manual_seed(3)
        for side in ("right", "left"):
            x = torch.cat([torch.randn(6, 3, generator=g) * 0.1, torch.randn(6, 96, generator=g)], 1)
            th = kinematics.TorchHand(file, side)
            rot = rot6d_to_rotmat(x[:, 3:].reshape(6, 16, 6).double()).numpy()
            v_ref, j_ref = hands[side].forward(rot, x[:, :3].double().numpy() + hands[side].joints[0])
            self.assertLess(np.abs(th.joints(x).numpy() - j_ref).max(), 1e-6)
            self.assertLess(np.abs(th.vertices(x, torch.arange(th.num_vertices)).numpy() - v_ref).max(), 1e-6)
            x.requires_grad_(True)
            th.joints(x).sum().backward()
            self.assertTrue(torch.isfinite(x.grad).all())


class HoldingFramesTest(unittest.TestCase):
    def test_frames_where_the_object_moves(self):
        x = torch.zeros(1, 6, 4, 3)
        x[0, 3:, :, 2] = 0.01                     # lifted 1 cm between frames 2 and 3: 0.3 m/s
        x[0, 4:, 0, 2] = 0.0105                   # one point a further 0.5 mm: 1.5 cm/s, below 3 cm/s
        valid = torch.tensor([[True] * 5 + [False]])
        self.assertEqual(refine.holding_frames(x, valid).tolist(), [[False, False, True, False, False, False]])


class AlignFramesTest(unittest.TestCase):
    def test_same_motion_is_matched_frame_by_frame_and_a_late_one_waits(self):
        t = torch.linspace(0, 1, 60)
        lift = lambda start: torch.cat([torch.clamp((t - start) * 4, 0, 1)[:, None].expand(-1, 3),  # noqa: E731
                                        torch.zeros(60, 7)], 1)
        self.assertTrue(torch.equal(refine.align_frames(lift(0.3), lift(0.3)), torch.arange(60)))
        match = refine.align_frames(lift(0.2), lift(0.5))   # the ground truth lifts 18 frames later
        self.assertTrue(bool((match[1:] >= match[:-1]).all()))
        for frame in (20, 25, 30):      # mid-lift: the same height, within one frame of the ramp (4/59)
            self.assertLess(abs(float(lift(0.5)[match[frame], 0] - lift(0.2)[frame, 0])), 4 / 59)


class LoopTest(unittest.TestCase):
    def _train(self, work, interrupt_at=None, steps=6, lr=0.1, recipe="toy loss"):
        torch.manual_seed(0)
        model = torch.nn.Linear(4, 2)
        opt = torch.optim.AdamW(model.parameters(), lr=lr)

        def step_fn(step, rng, gen):
            if step == interrupt_at:
                raise KeyboardInterrupt
            x = torch.randn(8, 4, generator=gen)
            return {"loss": ((model(x) - x[:, :2] * float(rng.random())) ** 2).mean()}

        return model, loop.run(work, "toy", model, opt, steps, step_fn, seed=5, schedule=loop.cosine(steps, 2),
                               log_every=3, recipe=recipe)

    @mock.patch.object(loop, "SNAPSHOT_SECONDS", -1)  # a snapshot after every step
    def test_resume_is_exact(self):
        with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
            straight, record = self._train(a)
            with self.assertRaises(KeyboardInterrupt):
                self._train(b, interrupt_at=4)
            self.assertTrue(os.path.exists(os.path.join(b, "state", "toy.pt")))
            resumed, _ = self._train(b)
            for p, q in zip(straight.parameters(), resumed.parameters()):
                self.assertTrue(torch.equal(p, q))
            self.assertEqual(record["steps"], 6)
            again, _ = self._train(b)  # finished: loaded, not trained again
            self.assertTrue(torch.equal(again.weight, straight.weight))

    def test_another_recipe_is_refused(self):
        with tempfile.TemporaryDirectory() as work:
            self._train(work)
            for change, words in (({"steps": 8}, "steps 6 -> 8"), ({"lr": 0.2}, "'lr': 0.1"),
                                  ({"recipe": "toy loss x2"}, "recipe 'toy loss' -> 'toy loss x2'")):
                with self.assertRaisesRegex(loop.StageMismatch, f"toy.done.pt was trained by another recipe.*"
                                                                f"{re.escape(words)}.*delete .*toy\\*.pt"):
                    self._train(work, **change)
            self._train(work)  # the same recipe: loaded

    @mock.patch.object(loop, "SNAPSHOT_SECONDS", -1)
    def test_another_recipe_is_refused_on_resume(self):
        with tempfile.TemporaryDirectory() as work:
            with self.assertRaises(KeyboardInterrupt):
                self._train(work, interrupt_at=3)
            with self.assertRaisesRegex(loop.StageMismatch, "toy.pt was trained by another recipe"):
                self._train(work, steps=7)
            self._train(work)  # the recipe it was started with resumes

    def test_files_from_before_recipes_are_taken(self):
        with tempfile.TemporaryDirectory() as work:
            model, _ = self._train(work)
            path = os.path.join(work, "state", "toy.done.pt")
            done = torch.load(path)
            del done["recipe"]
            torch.save(done, path)
            again, _ = self._train(work, steps=8)
            self.assertTrue(torch.equal(again.weight, model.weight))


class LossTest(unittest.TestCase):
    def test_masked_mse_ignores_padding(self):
        pred, target = torch.zeros(2, 3, 4), torch.zeros(2, 3, 4)
        pred[0, 2] = 5.0  # a padded frame
        mask = torch.tensor([[True, True, False], [True, False, False]])
        self.assertEqual(float(motion.masked_mse(pred, target, mask, torch.ones(4))), 0.0)
        pred[1, 0, 0] = 2.0
        w = motion.feature_weights(4, 10.0)
        self.assertAlmostEqual(float(motion.masked_mse(pred, target, mask, w)), 40.0 / (3 * 4), places=5)

    def test_velocity_mse_weighs_jitter_not_offsets(self):
        target = torch.linspace(0, 1, 5)[None, :, None].repeat(1, 1, 2)
        mask = torch.tensor([[True, True, True, True, False]])
        ones = torch.ones(2)
        self.assertAlmostEqual(float(motion.velocity_mse(target + 0.3, target, mask, ones)), 0.0, places=6)
        jitter = target + 0.1 * torch.tensor([1.0, -1, 1, -1, 50])[None, :, None]  # the padded frame is ignored
        self.assertAlmostEqual(float(motion.velocity_mse(jitter, target, mask, ones)), 0.04, places=5)

    def test_acceleration_mse_weighs_jitter_not_drift(self):
        target = torch.linspace(0, 1, 5)[None, :, None].repeat(1, 1, 2) ** 2
        mask = torch.tensor([[True, True, True, True, False]])
        ones = torch.ones(2)
        drift = target + 0.3 * torch.arange(5.0)[None, :, None]  # a constant velocity error
        self.assertAlmostEqual(float(motion.acceleration_mse(drift, target, mask, ones)), 0.0, places=6)
        self.assertGreater(float(motion.velocity_mse(drift, target, mask, ones)), 0.05)
        jitter = target + 0.1 * torch.tensor([1.0, -1, 1, -1, 50])[None, :, None]  # the padded frame is ignored
        self.assertAlmostEqual(float(motion.acceleration_mse(jitter, target, mask, ones)), 0.16, places=5)

    def test_path_mse_weighs_where_the_object_went_not_where_it_started(self):
        target = torch.zeros(1, 4, 10)
        target[0, :, 2] = torch.tensor([0.0, 0.05, 0.1, 9.0])  # lifted 10 cm; the padded frame is ignored
        mask = torch.tensor([[True, True, True, False]])
        shifted = target.clone()
        shifted[..., :3] += 0.2
        self.assertAlmostEqual(float(motion.path_mse(shifted, target, mask)), 0.0, places=6)
        still = torch.zeros(1, 4, 10)  # left on the table
        self.assertAlmostEqual(float(motion.path_mse(still, target, mask)), (0.05 ** 2 + 0.1 ** 2) / 9, places=6)
        turned = target.clone()
        turned[..., 3:] = 1.0  # rotation and articulation are L_diff's
        self.assertEqual(float(motion.path_mse(turned, target, mask)), 0.0)


class DistanceLossTest(unittest.TestCase):
    def test_only_pairs_nearer_than_2_cm_count(self):
        """L_dm over the near pairs alone equals the masked mean over all (joint, point)
        distances it replaced; a perfect prediction costs nothing."""
        try:
            path = handlib.default_hand_path()
        except (OSError, SystemExit) as e:
            raise unittest.SkipTest(f"no hand model: {e}")
        file = t2h_gguf.read(path)
        hands = {side: kinematics.TorchHand(file, side) for side in ("left", "right")}
        g = torch.Generator().manual_seed(5)
        bsz, n_frames, n_points = 2, 3, 40
        b = {k: torch.cat([torch.randn(bsz, n_frames, 3, generator=g) * 0.05,
                           torch.randn(bsz, n_frames, 96, generator=g)], -1) for k in ("x_lhand", "x_rhand")}
        b["x_obj"] = torch.zeros(bsz, n_frames, 10)
        b["x_obj"][..., 3:9] = torch.tensor([1.0, 0, 0, 1, 0, 0])  # rot6d of the identity
        joints = torch.stack([hands["right"].joints(b["x_rhand"][i, :1])[0] for i in range(bsz)])  # [B, 21, 3]
        b["points"] = torch.cat([joints[:, :20] + torch.randn(bsz, 20, 3, generator=g) * 0.01,
                                 torch.randn(bsz, n_points - 20, 3, generator=g) * 0.3], 1)
        b["top"] = torch.zeros(bsz, n_points)
        b["valid_l"] = torch.tensor([[False] * 3, [True] * 3])
        b["valid_r"] = torch.ones(bsz, n_frames, dtype=torch.bool)
        sel = torch.arange(n_points)
        truth = (b["x_lhand"], b["x_rhand"], b["x_obj"])
        self.assertEqual(float(motion.distance_loss(hands, truth, b, sel)[0]), 0.0)
        preds = tuple(x + torch.randn(x.shape, generator=g) * 0.003 for x in truth)
        posed = [motion.transform_object_points(x, b["points"], motion.OBJECT_CONVENTION, b["top"])
                 for x in (preds[2], b["x_obj"])]
        total, count, pairs = 0.0, 0, 0
        for k, (side, key, mask) in enumerate((("left", "x_lhand", "valid_l"), ("right", "x_rhand", "valid_r"))):
            m = b[mask]
            d_pred = torch.cdist(hands[side].joints(preds[k][m]), posed[0][m])
            d_gt = torch.cdist(hands[side].joints(b[key][m]), posed[1][m])
            near = d_gt < motion.CONTACT_DISTANCE
            total, count = total + float(((d_pred - d_gt) ** 2 * near).sum()), count + int(near.sum())
            pairs += d_gt.numel()
        self.assertGreater(count, 20)
        self.assertLess(count, pairs)  # far pairs exist and are left out
        dm = float(motion.distance_loss(hands, preds, b, sel)[0])
        self.assertAlmostEqual(dm, total / count, delta=1e-4 * total / count)


class Bfloat16Test(unittest.TestCase):
    def test_bfloat16_matmuls_within_the_block_only(self):
        net = motion.build(32, 2, 64, 2, 16)
        g = torch.Generator().manual_seed(2)
        with torch.no_grad():
            for p in net.seqTransEncoder.parameters():
                p.add_(torch.randn(p.shape, generator=g) * 0.1)  # residual branches that compute something
        x = torch.randn(7, 2, 32, generator=g)
        encoder = net.seqTransEncoder
        before = encoder(x)
        with motion.bfloat16_matmuls(encoder):
            inside = encoder(x)
        after = encoder(x)
        self.assertEqual(inside.dtype, torch.float32)  # the residual stream stays float32
        self.assertTrue(torch.equal(before, after))
        self.assertTrue(all("forward" not in vars(layer) for layer in encoder.layers))
        err = float((inside - before).abs().max())
        self.assertGreater(err, 0.0)  # bfloat16 rounding was there
        self.assertLess(err, 0.1)  # on LayerNorm outputs of std 1


class MotionInitTest(unittest.TestCase):
    def test_build_starts_inputs_large_and_branches_small_but_not_zero(self):
        """build(): x_t's embedding INPUT_GAIN x PyTorch's (translations TRANSLATION_GAIN x more),
        every residual branch and the translation rows non-zero (from zero the direction's
        text-and-frame product was a saddle), and x̂0 moves with x_t."""
        net = motion.build(192, 4, 384, 4, 256)  # the default model's size
        torch.manual_seed(0)
        default = TextHOM(hand_nfeats=99, obj_nfeats=10, latent_dim=192, ff_size=384, num_layers=4, num_heads=4,
                          dropout=0.0, clip_dim=256)
        for layer in net.seqTransEncoder.layers:
            self.assertGreater(float(layer.self_attn.out_proj.weight.std()), 0.03)  # Xavier: sqrt(2 / 384) = 0.072
            self.assertGreater(float(layer.linear2.weight.std()), 0.01)
        for name in ("init_fc_rhand", "init_fc_obj"):
            w, w0 = getattr(net, name).fc.weight, getattr(default, name).fc.weight
            torch.testing.assert_close(w[:, 3:], motion.INPUT_GAIN * w0[:, 3:])
            torch.testing.assert_close(w[:, :3], motion.INPUT_GAIN * motion.TRANSLATION_GAIN * w0[:, :3])
        for head in (net.out_fc_lhand, net.out_fc_rhand, net.out_fc_obj):
            rows = head.fc.weight[:3]
            self.assertAlmostEqual(float(rows.std()), motion.HEAD_TRANSLATION_STD, delta=0.2 * motion.HEAD_TRANSLATION_STD)
            self.assertEqual(float(head.fc.bias[:3].abs().max()), 0.0)
        gen = torch.Generator().manual_seed(1)
        x = [torch.randn(2, 6, n, generator=gen) for n in (99, 99, 10)]
        cond = (torch.randn(2, 2052, generator=gen), torch.zeros(2, dtype=torch.long), torch.randn(2, 256, generator=gen))
        with torch.no_grad():
            a = net(x[0], x[1], x[2], *cond)[1]
            b = net(x[0], x[1] + 0.1 * torch.randn(2, 6, 99, generator=gen), x[2], *cond)[1]
        self.assertGreater(float((a - b).norm() / a.norm()), 0.01)


class DirectionTest(unittest.TestCase):
    """The direction a pass names: its axis in c_text, the amplification the motion stage trains
    on, and its fold into embed_text (the file then takes c_text as it is)."""

    TEXTS = ["Pass the mug from the right hand to the left hand.", "Pass the box from the left hand to the right hand.",
             "Pick up the mug.", "Pass the ball from the right hand to the left hand.", "Pass the mug to the other hand."]

    def data(self):
        gen = torch.Generator().manual_seed(3)
        return types.SimpleNamespace(text=self.TEXTS, c_text=torch.randn(len(self.TEXTS), 16, generator=gen))

    def test_axis_joins_the_two_directions_means(self):
        data = self.data()
        axis, directed = motion.direction_axis(data)
        self.assertEqual(list(directed), [0, 1, 3])
        way = (data.c_text[0] + data.c_text[3]) / 2 - data.c_text[1]  # right hand first minus left hand first
        torch.testing.assert_close(axis, way / way.norm())
        data.text = self.TEXTS[:1] + self.TEXTS[2:]  # right hand first only
        self.assertEqual(motion.direction_axis(data)[0], None)

    def test_amplified_scales_the_axis_component_only(self):
        data = self.data()
        axis, _ = motion.direction_axis(data)
        out = motion.amplified(data, axis)
        self.assertIsNot(out.c_text, data.c_text)
        torch.testing.assert_close(out.c_text @ axis, motion.DIRECTION_GAIN * (data.c_text @ axis))
        rest = lambda c: c - (c @ axis)[:, None] * axis[None]  # noqa: E731
        torch.testing.assert_close(rest(out.c_text), rest(data.c_text))

    def test_batches_drawn_among_the_directed_sequences(self):
        data = datalib.MotionData.__new__(datalib.MotionData)  # only the length order is used
        data.n, data.length = 50, torch.from_numpy(np.random.default_rng(1).permutation(50) + 30)
        data.order = np.argsort(data.length.numpy(), kind="stable")
        among = [3, 7, 11, 20, 21, 40]
        rng = np.random.default_rng(0)
        drawn = [data.indices(rng, 4, among) for _ in range(30)]
        self.assertTrue(all(len(set(d)) == 4 and set(d) <= set(among) for d in drawn))
        self.assertEqual(set(np.concatenate(drawn)), set(among))

    def test_folded_network_on_c_text_is_the_trained_one_on_amplified(self):
        data = self.data()
        axis, _ = motion.direction_axis(data)
        net = motion.build(32, 1, 64, 2, 16).eval()
        gen = torch.Generator().manual_seed(4)
        x = [torch.randn(5, 4, n, generator=gen) for n in (99, 99, 10)]
        feat, t = torch.randn(5, 2052, generator=gen), torch.full((5,), 300, dtype=torch.long)
        with torch.no_grad():
            trained = net(*x, feat, t, motion.amplified(data, axis).c_text)
            plain = net(*x, feat, t, data.c_text)
            motion.fold_amplification(net, axis)
            folded = net(*x, feat, t, data.c_text)
        self.assertGreater(float((trained[2] - plain[2]).abs().max()), 1e-3)  # the amplification matters
        for a, b in zip(trained, folded):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


class HeadRefitTest(unittest.TestCase):
    """refit_heads: each hand head becomes the least-squares fit of x0 on its inputs (its bias
    perturbed fits the batches worse), which the gradient-trained head was not (the error
    falls); the encoder and the object head are untouched."""

    class Data:
        """Batches of a tiny MotionData: x0's translations a fixed function of the frame (a
        hand that reaches), the rest noise."""

        def batch(self, rng, size):
            frames = 12
            gen = torch.Generator().manual_seed(int(rng.integers(1 << 30)))
            reach = torch.linspace(0.3, 0.0, frames)[None, :, None].expand(size, frames, 3)
            x = {k: 0.1 * torch.randn(size, frames, n, generator=gen) for k, n in (("x_lhand", 99), ("x_rhand", 99),
                                                                                 ("x_obj", 10))}
            for k in x:
                x[k][..., :3] += reach
            valid = torch.arange(frames)[None] < torch.randint(6, frames + 1, (size, 1), generator=gen)
            return dict(x, valid=valid, valid_l=valid, valid_r=valid, obj=torch.zeros(size, dtype=torch.long),
                        contact=torch.zeros(size, 1024), scale=torch.ones(size), centroid=torch.zeros(size, 3),
                        c_text=torch.randn(size, 8, generator=gen))

    def fit_error(self, net, data, seed, batches):
        """Sum of squared errors of the hand heads on refit_heads' own batches."""
        total = 0.0
        for step in range(batches):
            rng, gen = loop.step_generators(seed, "texthom_heads", step)
            b = data.batch(rng, 4)
            with torch.no_grad():
                preds, _ = motion.noised_prediction(net.eval(), motion.Schedule(), b, torch.zeros(1, 1024), gen)
            total += sum(float(((p - b[k]) ** 2)[b[m]].sum()) for p, k, m in zip(
                preds, ("x_lhand", "x_rhand"), ("valid_l", "valid_r")))
        return total

    def test_heads_become_the_least_squares_fit(self):
        net = motion.build(16, 1, 32, 2, 8)
        data = self.Data()
        refit = ("out_fc_lhand.", "out_fc_rhand.")
        kept = {k: v.clone() for k, v in net.state_dict().items() if not k.startswith(refit)}
        record = motion.refit_heads(net, data, torch.zeros(1, 1024), 6, 4, seed=5)
        for key in ("x_lhand", "x_rhand"):
            self.assertLess(record["final"][f"{key} after"], 0.5 * record["final"][f"{key} before"])
        for k, v in net.state_dict().items():
            if not k.startswith(refit):
                torch.testing.assert_close(v, kept[k], rtol=0, atol=0)
        best = self.fit_error(net, data, 5, 6)
        gen = torch.Generator().manual_seed(2)
        for head in (net.out_fc_lhand.fc, net.out_fc_rhand.fc):
            with torch.no_grad():
                delta = 1e-2 * torch.randn(head.bias.shape, generator=gen)
                head.bias.add_(delta)
                self.assertGreater(self.fit_error(net, data, 5, 6), best)
                head.bias.sub_(delta)


class RefinerInitTest(unittest.TestCase):
    def test_hand_inputs_are_standardised_and_the_rest_kept(self):
        """standardize_hand_inputs: a hand feature one std above its mean moves the embedding
        by INPUT_GAIN x its default column, the mean hand maps to the default bias, the
        object's features keep their columns; refinement starts as the coarse hand."""
        net = refine.build(16, 1, 32, 2, num_points=8)
        hand = refine.HAND_FEATURES
        gen = torch.Generator().manual_seed(3)
        scale = 10.0 ** (-3 * torch.rand(hand + 16, generator=gen))   # mm to m spreads, as the real inputs
        x = [torch.randn(2, 7, hand + 16, generator=gen) * scale + 0.3 for _ in range(2)]
        masks = (torch.tensor([[True] * 7, [True] * 4 + [False] * 3]), torch.ones(2, 7, dtype=torch.bool))
        before = [(e.fc.weight.clone(), e.fc.bias.clone()) for e in (net.init_fc_lhand, net.init_fc_rhand)]
        refine.standardize_hand_inputs(net, x, masks)
        for embed, (w0, b0), xs, m in zip((net.init_fc_lhand, net.init_fc_rhand), before, x, masks):
            feats = xs[m][:, :hand]
            std = feats.std(0).clamp(min=refine.SIGMA_FLOOR)
            w = embed.fc.weight
            torch.testing.assert_close(w[:, :hand] * std, refine.INPUT_GAIN * w0[:, :hand])
            torch.testing.assert_close(w[:, :hand] @ feats.mean(0) + embed.fc.bias, b0, atol=1e-5, rtol=1e-5)
            self.assertTrue(torch.equal(w[:, hand:], w0[:, hand:]))
        for layer in net.seqTransEncoder.layers:
            self.assertEqual(float(layer.linear2.weight.abs().max()), 0.0)
        out = net(x[0], x[1], *masks)
        self.assertTrue(torch.equal(out[1], x[1][..., :99]))


if __name__ == "__main__":
    unittest.main()
