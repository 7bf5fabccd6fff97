"""weights_tools/convert.py on release-shaped checkpoints (issue #38, item 12): the
checkpoints of one dataset are refused with another's --dataset, before anything is
written, naming both feature counts; --hand-file's flat_hand_mean gives way to the
dataset's, with a note.

    T2H_CLIP_VOCAB=bpe_simple_vocab_16e6.txt.gz /usr/bin/python3 -m unittest discover -s weights_tools/tests -p test_convert.py
"""

import contextlib
import io
import os
import sys
import tempfile
import unittest

import numpy as np
import torch

torch.set_num_threads(1)
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)
import convert  # noqa: E402
import random_model  # noqa: E402
import t2h_gguf  # noqa: E402
from parity_hand import synth_mano  # noqa: E402
from reference.texthom import TextHOM  # noqa: E402
from stages import hand  # noqa: E402

VOCAB = os.environ.get("T2H_CLIP_VOCAB", random_model.DEFAULT_VOCAB)


class TestConvertChecksTheDataset(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        root = cls.tmp.name
        nets = random_model.build_networks("small")
        s = random_model.SIZES["small"]
        cls.ckpt = {}
        for features in (9, 10):
            nets["texthom"] = TextHOM(obj_nfeats=features, latent_dim=s["d"], ff_size=s["ffn"], num_layers=s["layers"],
                                      clip_dim=s["clip_width"]).eval()
            cls.ckpt[features], cls.clip = random_model.save_release_files(nets, os.path.join(root, f"release{features}"))
        # A hand layer file whose flat_hand_mean is True (what the open hand says).
        rng = np.random.default_rng(3)
        w = t2h_gguf.Writer(model_kind="test", name="hand layer, flat", tool="weights_tools/tests/test_convert.py")
        hand.export(w, {side: synth_mano(rng, side) for side in hand.SIDES}, flat_hand_mean=True)
        cls.hand_file = os.path.join(root, "hand.t2h.gguf")
        w.write(cls.hand_file)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def convert(self, features, dataset, out):
        argv = ["--dataset", dataset, "--checkpoints", self.ckpt[features], "--clip", self.clip, "--vocab", VOCAB,
                "--hand-file", self.hand_file, "-o", out]
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            convert.main(argv)
        return err.getvalue()

    def test_other_datasets_checkpoints_are_refused(self):
        for features, dataset, want in ((9, "arctic", 10), (10, "grab", 9), (10, "h2o", 9)):
            out = os.path.join(self.tmp.name, f"never_{dataset}.t2h.gguf")
            with self.assertRaises(SystemExit) as e:
                self.convert(features, dataset, out)
            message = str(e.exception.code)
            self.assertIn(f"has {features} object features", message)
            self.assertIn(f"--dataset {dataset}'s object vector has {want}", message)
            self.assertIn("texthom.pth", message)
            self.assertFalse(os.path.exists(out))

    def test_the_datasets_pose_mean_wins_over_the_hand_files(self):
        out = os.path.join(self.tmp.name, "arctic.t2h.gguf")
        err = self.convert(10, "arctic", out)
        f = t2h_gguf.read(out)
        self.assertEqual(f.metadata["text2hoi.hand.flat_hand_mean"][1], False)  # ARCTIC's release: MANO's hands_mean
        self.assertIn("flat_hand_mean is True; the dataset's release uses False, which is written", err)
        out = os.path.join(self.tmp.name, "grab.t2h.gguf")
        err = self.convert(9, "grab", out)
        self.assertEqual(t2h_gguf.read(out).metadata["text2hoi.hand.flat_hand_mean"][1], True)
        self.assertNotIn("note", err)  # the same setting: nothing to say


if __name__ == "__main__":
    unittest.main()
