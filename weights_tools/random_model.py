"""Release-shaped networks with random weights: the end-to-end test's model, and the
untrained demo model that README command (1) runs until the embedded default is trained.

    /usr/bin/python3 weights_tools/random_model.py --hand-file HANDS.t2h.gguf -o demo.t2h.gguf

writes the release's five checkpoints and a CLIP state_dict of random networks (small
widths by default, --size paper for the release's) into a temporary folder, a lumpy
mug-sized mesh as the catalogue's only object ("mug"), and converts them with
weights_tools/convert.py, taking the hand layer from --hand-file (e.g. our open hand).
The networks are untrained: the motion it gives is noise, only the machinery is real.
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np
import torch

TOOLS = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, TOOLS)
from reference.clip_text import CLIPTextTower  # noqa: E402
from reference.cvae import ContactCVAE, LengthCVAE  # noqa: E402
from reference.pointnet import PointNetFeat  # noqa: E402
from reference.refiner import Refiner  # noqa: E402
from reference.texthom import TextHOM  # noqa: E402

DEFAULT_VOCAB = os.path.join(TOOLS, "..", "..", "shared", "data", "clip", "bpe_simple_vocab_16e6.txt.gz")
SIZES = {
    # text width/layers, motion width/layers/ffn, refiner width/layers/ffn
    "small": dict(clip_width=128, clip_layers=2, d=64, layers=2, ffn=128, rd=64, rlayers=2, rffn=128),
    "paper": dict(clip_width=512, clip_layers=12, d=512, layers=8, ffn=1024, rd=512, rlayers=8, rffn=1024),
}
CHECKPOINT_NAMES = ("texthom", "refiner", "seq_cvae", "pointfeat", "contact_estimator")


def randomise_batch_norms(module, gen):
    """Non-trivial running statistics, so BatchNorm in eval mode does something."""
    for m in module.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.copy_(torch.randn(m.running_mean.shape, generator=gen) * 0.1)
            m.running_var.copy_(torch.rand(m.running_var.shape, generator=gen) + 0.5)
    return module


def build_networks(size):
    """Random reference networks (eval mode), keyed by their checkpoint names plus "clip"."""
    s = SIZES[size]
    torch.manual_seed(1234)
    gen = torch.Generator().manual_seed(99)
    text = s["clip_width"]
    nets = dict(
        clip=CLIPTextTower(width=text, layers=s["clip_layers"], heads=text // 64, embed_dim=text),
        texthom=TextHOM(latent_dim=s["d"], ff_size=s["ffn"], num_layers=s["layers"], clip_dim=text),
        refiner=Refiner(latent_dim=s["rd"], ff_size=s["rffn"], num_layers=s["rlayers"]),
        seq_cvae=LengthCVAE(cond_dim=text),
        pointfeat=randomise_batch_norms(PointNetFeat(), gen),
        contact_estimator=randomise_batch_norms(ContactCVAE(cond_dim=1 + 1088 + text), gen),
    )
    for net in nets.values():
        net.eval()
    return nets


def save_release_files(nets, out_dir):
    """The checkpoints as the release saves them and CLIP's state_dict; returns their paths."""
    ckpt = os.path.join(out_dir, "checkpoints")
    os.makedirs(ckpt, exist_ok=True)
    for name in CHECKPOINT_NAMES:
        torch.save({"model": nets[name].state_dict()}, os.path.join(ckpt, f"{name}.pth"))
    clip_path = os.path.join(out_dir, "clip_text.pt")
    torch.save(nets["clip"].state_dict(), clip_path)
    return ckpt, clip_path


def blob_mesh(rng):
    """A closed, lumpy, mug-sized blob: a UV sphere with random radial bumps (metres)."""
    rings, segments = 40, 60
    theta = np.linspace(0, np.pi, rings)[1:-1]
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    radius = 0.05 * (1 + 0.15 * np.sin(3 * t) * np.cos(2 * p) + 0.05 * rng.standard_normal(t.shape))
    body = np.stack([radius * np.sin(t) * np.cos(p), radius * np.sin(t) * np.sin(p), 0.08 * np.cos(t)], -1).reshape(-1, 3)
    verts = np.concatenate([body, [[0, 0, 0.08], [0, 0, -0.08]]]).astype(np.float32)
    faces = []
    idx = lambda r, c: r * segments + c % segments  # noqa: E731
    for r in range(rings - 3):
        for c in range(segments):
            faces += [(idx(r, c), idx(r + 1, c), idx(r + 1, c + 1)), (idx(r, c), idx(r + 1, c + 1), idx(r, c + 1))]
    top, bottom = len(body), len(body) + 1
    last = rings - 3
    for c in range(segments):
        faces += [(top, idx(0, c), idx(0, c + 1)), (bottom, idx(last, c + 1), idx(last, c))]
    return verts, np.array(faces, dtype=np.int64)


def write_obj(path, verts, faces, top=None):
    """OBJ with float32-exact coordinates; ``top`` (per-vertex labels, optional) puts the
    articulated top part's vertices in group "top" (what convert.py and the CLI read)."""
    with open(path, "w") as f:
        group = None
        for k, v in enumerate(verts):
            if top is not None and np.any(top):
                g = "top" if top[k] else "base"
                if g != group:
                    f.write(f"g {g}\n")
                    group = g
            f.write("v %.9g %.9g %.9g\n" % tuple(float(x) for x in v))
        for a, b, c in faces:
            f.write(f"f {a + 1} {b + 1} {c + 1}\n")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-o", "--out", required=True)
    p.add_argument("--hand-file", required=True, help="weight file with the hand layer (e.g. the open hand)")
    p.add_argument("--size", choices=sorted(SIZES), default="small")
    p.add_argument("--vocab", default=DEFAULT_VOCAB)
    p.add_argument("--force", action="store_true")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ckpt, clip_path = save_release_files(build_networks(args.size), tmp)
        mesh = os.path.join(tmp, "mug.obj")
        write_obj(mesh, *blob_mesh(np.random.default_rng(11)))
        command = [sys.executable, os.path.join(TOOLS, "convert.py"), "--dataset", "grab", "--checkpoints", ckpt,
                   "--clip", clip_path, "--vocab", args.vocab, "--hand-file", args.hand_file, "--objects", "mug",
                   "--object-mesh", f"mug={mesh}", "--name", f"untrained demo ({args.size})", "--kind", "test.untrained",
                   "-o", args.out] + (["--force"] if args.force else [])
        subprocess.run(command, check=True)


if __name__ == "__main__":
    main()
