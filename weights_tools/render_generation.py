"""Draw a generation (the CLI's --json) as a PNG strip of frames, with the tools' rasteriser.

    /usr/bin/python3 weights_tools/render_generation.py --weights MODEL.t2h.gguf --json out.json --out out.png
        [--object mesh.obj] [--frames 6] [--size 320] [--still] [--coarse]

The hands are posed with the weight file's hand layer from the refined hand vectors
("params"; --coarse for the sampler's), the object is the catalogue's mesh of the JSON's
object_name (or --object, an OBJ whose "g top" group is an articulated top part, placed
by the JSON's object.placement) posed with the file's convention. Each frame carries its number; the prompt goes above.
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import t2h_gguf  # noqa: E402
from convert import read_obj  # noqa: E402
from synth import hand as handlib, render  # noqa: E402


def catalogue_mesh(file, name):
    prefix = f"objects.{name}."
    if prefix + "vertices" not in file.tensors:
        raise SystemExit(f"render_generation: the weight file has no mesh for '{name}': pass --object")
    top = file.tensor(prefix + "top") if prefix + "top" in file.tensors else None
    return file.tensor(prefix + "vertices"), file.tensor(prefix + "triangles"), top


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--weights", required=True)
    p.add_argument("--json", required=True, help="the CLI's --json output")
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--object", help="the object's mesh (.obj), when not the catalogue's")
    p.add_argument("--frames", type=int, default=6)
    p.add_argument("--size", type=int, default=320)
    p.add_argument("--coarse", action="store_true", help="the sampler's hands and object (before the refiner and holding)")
    p.add_argument("--still", action="store_true", help="a still camera on the whole motion (default: it follows the object)")
    args = p.parse_args(argv)
    with open(args.json) as f:
        gen = json.load(f)
    file = t2h_gguf.read(args.weights)
    if args.object:  # the user's mesh as the generation placed it (include/text2hoi/placement.hpp)
        vertices, triangles, top = read_obj(args.object)
        placement = gen["object"].get("placement")
        if placement:
            rotation = np.array(placement["rotation"], dtype=np.float64).reshape(3, 3)
            vertices = placement["scale"] * vertices @ rotation.T + placement["translation"]
        mesh = vertices, triangles, top
    else:
        mesh = catalogue_mesh(file, gen["object_name"])
    hands = handlib.load_hands(args.weights)
    key = "coarse" if args.coarse else "params"
    x_hands = {side: gen[side][key] for side in ("left", "right") if side in gen}
    rotation = file.value("text2hoi.dataset.object_rotation")
    x_obj = gen["object"]["coarse" if args.coarse and "coarse" in gen["object"] else "params"]
    view = None
    if args.still:  # one camera on the whole motion: the box of the object's and the wrists' paths
        o = np.asarray(x_obj, dtype=np.float64)
        radius = float(np.linalg.norm(np.asarray(mesh[0], dtype=np.float64), axis=1).max())
        points = [o[:, :3] + radius, o[:, :3] - radius] + [np.asarray(x)[:, :3] + hands[s].joints[0] for s, x in x_hands.items()]
        lo, hi = np.min([p.min(0) for p in points], 0), np.max([p.max(0) for p in points], 0)
        view = ((lo + hi) / 2, max(1.0, float(np.linalg.norm(hi - lo)) / 0.55))
    images = render.interaction_frames(mesh, x_obj, x_hands, hands, args.frames, (args.size, args.size),
                                       follow=not args.still, rotation=rotation, view=view)
    strip = render.tile(images, len(images))
    head = np.full((28, strip.shape[1], 3), 255, np.uint8)
    render.label(head, gen["prompt"][:strip.shape[1] // 8], scale=2, at=(6, 8))
    render.write_png(args.out, np.concatenate([head, strip], 0))
    print(f"render_generation: wrote {args.out} ({len(images)} frames of {gen['frames']})")


if __name__ == "__main__":
    main()
