"""Render the open hand (or any hand layer in a weight file) to a PNG contact sheet.

    /usr/bin/python3 weights_tools/open_hand/render_open_hand.py --out /tmp/hands.png
    /usr/bin/python3 weights_tools/open_hand/render_open_hand.py --weights open_hand.t2h.gguf --side left --out l.png

Rows: poses (rest, fist, pinch); columns: views (palm, back, thumb side, three-quarter).
Posed with the PyTorch reference layer (weights_tools/reference/mano.py); drawn by a
the tools' numpy rasteriser (synth/render.py, orthographic here), written as PNG with
zlib: no matplotlib or PIL needed. Poses are axis-angle in the rest frame of
build_open_hand.py (fingers -x, palm -y, thumb +z); see ``poses``.
"""

import argparse
import os
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))
import build_open_hand  # noqa: E402
import t2h_gguf  # noqa: E402
from reference import load  # noqa: E402
from reference.mano import ManoLayer  # noqa: E402
from synth.render import render, write_png  # noqa: E402

__all__ = ["flexion_axes", "poses", "main"]
SKIN = (224 / 255, 172 / 255, 140 / 255)

def flexion_axes(model):
    """Unit flexion axis of each finger joint [J, 3]: bone x palm normal, so that +angle
    turns the bone toward the palm (either hand; the wrist row is zero)."""
    rest = model["J_regressor"] @ model["v_template"]
    palm = np.array([0.0, -1.0, 0.0])
    axes = np.zeros_like(rest)
    parents = build_open_hand.MANO_PARENTS
    for chain, _ in build_open_hand.FINGERS:
        for k, j in enumerate(chain):
            end = rest[chain[k + 1]] if k + 1 < len(chain) else None
            bone = (end - rest[j]) if end is not None else rest[j] - rest[parents[j]]
            axis = np.cross(bone, palm)
            axes[j] = axis / np.linalg.norm(axis)
    return axes


def _reach(layer, axes, pose, free, scalar, goal, steps=300):
    """``pose`` with the joints ``free`` (3-DoF) and ``scalar`` (angle about their
    flexion ``axes`` only) changed by gradient descent to minimise goal(joints) plus a
    small pull to ``pose``."""
    axes = torch.tensor(axes, dtype=torch.float32)
    base = torch.tensor(pose, dtype=torch.float32)
    # Not exactly zero: Rodrigues has a zero gradient at the identity.
    delta = torch.full((len(free), 3), 1e-3, requires_grad=True)
    angle = torch.full((len(scalar),), 1e-3, requires_grad=True)
    opt = torch.optim.Adam([delta, angle], lr=0.02)
    betas = torch.zeros(1, layer.shapedirs.shape[-1])
    for _ in range(steps):
        p = base.clone()
        p[list(free)] = p[list(free)] + delta
        p[list(scalar)] = p[list(scalar)] + angle[:, None] * axes[list(scalar)]
        _, joints = layer(betas, p[None, 0], p[1:].reshape(1, -1))
        loss = goal(joints[0]) + 1e-4 * (delta.square().sum() + angle.square().sum())
        opt.zero_grad()
        loss.backward()
        opt.step()
    return p.detach().double().numpy()


def poses(model, layer):
    """Named axis-angle poses [J, 3] (joint 0 = global orientation, kept zero): rest;
    fist (fingers curled 90 / 100 / 60 degrees, thumb placed over the middle phalanges by
    gradient descent); pinch (index and thumb tips brought together, the other fingers
    slightly curled)."""
    axes = flexion_axes(model)
    nj = len(axes)
    fist = np.zeros((nj, 3))
    for chain, _ in build_open_hand.FINGERS[:4]:
        for j, deg in zip(chain, (90, 100, 60)):
            fist[j] = np.radians(deg) * axes[j]
    # Thumb tip on the outside of the index and middle fingers' middle phalanges.
    def over_fingers(joints):
        target = joints[[2, 3, 5, 6]].mean(0) + torch.tensor([0.0, -0.012, 0.0])
        return (joints[16 + 4] - target).square().sum()
    fist = _reach(layer, axes, fist, free=(13,), scalar=(14, 15), goal=over_fingers)
    pinch = np.zeros((nj, 3))
    for chain, _ in build_open_hand.FINGERS[1:4]:
        for j, deg in zip(chain, (25, 30, 15)):
            pinch[j] = np.radians(deg) * axes[j]
    for j, deg in zip((1, 2, 3), (30, 40, 15)):
        pinch[j] = np.radians(deg) * axes[j]
    pinch = _reach(layer, axes, pinch, free=(13,), scalar=(1, 2, 14, 15),
                   goal=lambda joints: (joints[16 + 4] - joints[16]).square().sum())
    return {"rest": np.zeros((nj, 3)), "fist": fist, "pinch": pinch}


def _views(fingers):
    """Camera rotations (rows: screen right, screen up, toward the viewer) with the
    fingers, along +x or -x (``fingers`` = +1 / -1), pointing up on screen."""
    def look(toward_viewer, up):
        f = np.asarray(toward_viewer, float) / np.linalg.norm(toward_viewer)
        u = np.asarray(up, float) - (np.dot(up, f)) * f
        u /= np.linalg.norm(u)
        return np.stack([np.cross(u, f), u, f])
    up = [fingers, 0, 0]
    return {
        "palm": look([0, -1, 0], up),
        "back": look([0, 1, 0], up),
        "thumb side": look([0, 0, 1], up),
        "three-quarter": look([-0.35 * fingers, -0.8, 0.6], up),
    }


def _load(path, side):
    model, tips = load.mano_model(t2h_gguf.read(path), side)
    return {k: v.astype(np.float64) if v.dtype.kind == "f" else v for k, v in model.items()}, tips


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--weights", help="weight file with hand.<side>.* (default: build the open hand)")
    parser.add_argument("--side", default="right", choices=("right", "left"))
    parser.add_argument("--size", type=int, default=320, help="pixels per view")
    parser.add_argument("--betas", type=float, nargs="*", default=[], help="shape coefficients")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.weights:
        model, tips = _load(args.weights, args.side)
    else:
        models, tips = build_open_hand.build()
        model = models[args.side]
    layer = ManoLayer(model, True, tips)
    betas = torch.zeros(1, model["shapedirs"].shape[2])
    betas[0, :len(args.betas)] = torch.tensor(args.betas)
    named = poses(model, layer)
    views = _views(-1 if args.side == "right" else 1)
    rows = []
    for name, pose in named.items():
        pose = torch.tensor(pose, dtype=torch.float32).reshape(1, -1)
        with torch.no_grad():
            verts, _ = layer(betas, pose[:, :3], pose[:, 3:])
        v = verts[0].double().numpy()
        centre = (v.max(0) + v.min(0)) / 2
        extent = 0.55 * (v.max(0) - v.min(0)).max()
        rows.append(np.concatenate([render([(v, model["f"], SKIN)], eye=centre + view[2], target=centre, up=view[1],
                                           size=(args.size, args.size), extent=extent) for view in views.values()], 1))
        print(f"{name}: drawn")
    write_png(args.out, np.concatenate(rows, 0))
    print(f"wrote {args.out}: rows {', '.join(named)}; columns {', '.join(views)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
