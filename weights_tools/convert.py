"""Convert the released Text2HOI checkpoints of one dataset into one text2hoi weight file.

    /usr/bin/python3 weights_tools/convert.py --dataset grab \\
        --checkpoints Text2HOI/checkpoints/grab --clip ViT-B-32.pt \\
        --vocab bpe_simple_vocab_16e6.txt.gz --mano-dir mano_v1_2/models \\
        -o text2hoi_grab.t2h.gguf [--dtype f16] [--force]

Inputs: the release's five checkpoints (dicts whose "model" entry is the state_dict:
texthom.pth, refiner.pth, seq_cvae.pth, pointfeat.pth, contact_estimator.pth; each may
be given on its own with --texthom etc.), OpenAI's CLIP ViT-B-32.pt (a TorchScript
archive, or a plain state_dict file), CLIP's BPE vocabulary, and the user's own MANO
model files (MANO's licence forbids shipping them, so the output of a conversion with
MANO must not be redistributed either). Instead of MANO, --hand-file copies the hand
layer (hand.* tensors, text2hoi.hand.* metadata) of another weight file, e.g. our open
hand (weights_tools/open_hand/build_open_hand.py); where the release sets the pose mean
of --dataset (flat for grab and h2o, MANO's hands_mean for arctic), that setting wins over
the file's text2hoi.hand.flat_hand_mean, with a note when they differ. --object-mesh
NAME=FILE.obj adds a catalogue mesh (objects.NAME.vertices / .triangles) for a catalogue
name.

Checkpoints of another dataset are refused before anything is written: TextHOM's object
vector has 9 features (translation, rot6d) for grab and h2o, 10 (and the top part's angle)
for arctic and synth.

Output: the stages of weights_tools/FORMAT.md under their prefixes (clip, seq_cvae,
pointfeat, contact_estimator, texthom, diffusion metadata, refiner, hand.right,
hand.left), the tokenizer, the dataset's conventions (object rotation, articulation,
flat hand mean) and its object catalogue names (text2hoi.objects.names; the dataset
meshes themselves are not part of the release and are passed to the library by the
user), and provenance: the SHA-256 of every input file and this command line.
An existing output is kept unless --force; a failed conversion leaves it untouched.
"""

import argparse
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import t2h_gguf  # noqa: E402
from convert_mano import DATASET_FLAT_HAND_MEAN, read_mano_pkl  # noqa: E402
from stages import clip, cvae, diffusion, geometry, hand, pointnet, refiner, texthom  # noqa: E402

CONVERTER_VERSION = "1"
CHECKPOINTS = ("texthom", "refiner", "seq_cvae", "pointfeat", "contact_estimator")

# Object catalogue of each dataset, in the release's order (constants/*_constants.py;
# H2O's list starts with an empty entry that the release skips).
OBJECT_NAMES = {
    "grab": [
        "elephant", "headphones", "cylinderlarge", "hand", "spherelarge", "toruslarge", "wristwatch",
        "stapler", "flute", "table", "train", "pyramidmedium", "wineglass", "scissors", "gamecontroller",
        "spheresmall", "pyramidsmall", "knife", "mouse", "torusmedium", "watch", "cylindermedium", "phone",
        "banana", "cylindersmall", "apple", "toothbrush", "coffeemug", "bowl", "cup", "cubemedium",
        "pyramidlarge", "cubesmall", "alarmclock", "teapot", "duck", "camera", "waterbottle", "airplane",
        "fryingpan", "body", "lightbulb", "torussmall", "stamp", "hammer", "spheremedium", "binoculars",
        "doorknob", "toothpaste", "cubemiddle", "stanfordbunny", "cubelarge", "piggybank", "mug",
        "rubberduck", "eyeglasses", "flashlight",
    ],
    "h2o": ["book", "espresso", "lotion", "spray", "milk", "cocoa", "chips", "cappuccino"],
    "arctic": ["box", "capsulemachine", "ketchup", "laptop", "microwave", "mixer", "notebook", "phone",
               "scissors", "waffleiron"],
    "synth": [],  # our generated data (weights_tools/synth): the catalogue comes with --objects
}


def load_checkpoint(path):
    """The state_dict of a release checkpoint: torch.save({"model": state_dict, ...})."""
    try:
        data = torch.load(path, map_location="cpu")
    except Exception as e:  # noqa: BLE001 — torch raises many kinds; the message names the file
        raise SystemExit(f"convert: cannot read checkpoint '{path}': {e}")
    if not isinstance(data, dict) or "model" not in data or not isinstance(data["model"], dict):
        raise SystemExit(f"convert: '{path}' is not a Text2HOI checkpoint (a dict with a 'model' state_dict)")
    return data["model"]


def read_obj(path):
    """Vertices [V, 3] float32, triangles [F, 3] int32 (polygons as fans) and the top-part
    labels [V] uint8 of an OBJ: vertices listed after a "g top" / "o top" line are the
    articulated top part (None when no such group)."""
    vertices, triangles, top, in_top, has_top = [], [], [], False, False
    with open(path) as f:
        for line in f:
            parts = line.split()
            if parts and parts[0] in ("g", "o"):
                in_top = parts[1:] == ["top"]
                has_top = has_top or in_top
            elif parts and parts[0] == "v":
                vertices.append([float(x) for x in parts[1:4]])
                top.append(in_top)
            elif parts and parts[0] == "f":
                ids = [int(p.split("/")[0]) for p in parts[1:]]
                ids = [i - 1 if i > 0 else len(vertices) + i for i in ids]
                triangles += [[ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1)]
    if not vertices or not triangles:
        raise SystemExit(f"convert: '{path}' has no vertices or no faces")
    labels = np.asarray(top, np.uint8) if has_top else None
    return np.asarray(vertices, np.float32), np.asarray(triangles, np.int32), labels


def object_features(dataset):
    """The size of the dataset's object vector: translation, rot6d and, for articulated
    objects, the top part's angle."""
    return 10 if geometry.CONVENTIONS[dataset][1] else 9


def check_object_features(state_dict, path, dataset):
    """TextHOM's object features (init_fc_obj.fc.weight [d_model, O]) must be the dataset's:
    the loader would refuse the file ("the stages disagree")."""
    weight = state_dict.get("init_fc_obj.fc.weight")
    if weight is None or len(weight.shape) != 2:
        raise SystemExit(f"convert: '{path}' has no init_fc_obj.fc.weight [d_model, object features]: not a TextHOM checkpoint")
    have, want = int(weight.shape[1]), object_features(dataset)
    if have != want:
        raise SystemExit(f"convert: '{path}' has {have} object features (init_fc_obj.fc.weight is {list(weight.shape)}), but "
                         f"--dataset {dataset}'s object vector has {want}: the checkpoints are of another dataset")


def copy_hand_layer(writer, source, flat_hand_mean):
    """The hand.* tensors (as stored) and text2hoi.hand.* metadata of another weight file;
    ``flat_hand_mean`` (None: the file's) replaces the file's setting, with a note when it differs."""
    tensors = [n for n in source.tensors if n.startswith("hand.")]
    if not tensors:
        raise SystemExit("convert: --hand-file has no hand.* tensors")
    for name in tensors:
        writer.add_tensor(name, source.tensor(name), source.tensors[name].dtype)
    for key, (type_, value) in source.metadata.items():
        if key == "text2hoi.hand.flat_hand_mean" and flat_hand_mean is not None:
            if bool(value) != flat_hand_mean:
                print(f"convert: note: --hand-file's {key} is {bool(value)}; the dataset's release uses {flat_hand_mean}, "
                      "which is written", file=sys.stderr)
            value = flat_hand_mean
        if key.startswith("text2hoi.hand."):
            writer.add(key, value, type_)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--dataset", required=True, choices=sorted(OBJECT_NAMES))
    p.add_argument("--checkpoints", help="folder holding the five *.pth of the dataset")
    for name in CHECKPOINTS:
        p.add_argument(f"--{name}", help=f"{name}.pth (default: CHECKPOINTS/{name}.pth)")
    p.add_argument("--clip", required=True, help="CLIP ViT-B-32.pt (TorchScript) or a state_dict file")
    p.add_argument("--vocab", required=True, help="CLIP's bpe_simple_vocab_16e6.txt.gz (or one in its format)")
    p.add_argument("--merges", default=str(clip.CLIP_N_MERGES),
                   help="merge lines of --vocab to use: a count (CLIP's %(default)s) or 'all'")
    p.add_argument("--manifest", help="a JSON file stored as metadata text2hoi.training.manifest")
    p.add_argument("--mano-dir", help="folder with MANO_RIGHT.pkl and MANO_LEFT.pkl")
    p.add_argument("--mano-right", help="MANO_RIGHT.pkl (overrides --mano-dir)")
    p.add_argument("--mano-left", help="MANO_LEFT.pkl (overrides --mano-dir)")
    p.add_argument("--hand-file", help="a weight file whose hand layer to copy (instead of MANO)")
    p.add_argument("--objects", help="comma-separated catalogue names (default: the dataset's)")
    p.add_argument("--object-mesh", action="append", default=[], metavar="NAME=FILE.obj",
                   help="a catalogue object's mesh (OBJ, metres); may be repeated")
    p.add_argument("--dtype", choices=("f32", "f16"), default="f32", help="storage of float tensors")
    p.add_argument("--name", help="general.name (default: Text2HOI (DATASET))")
    p.add_argument("--kind", help="text2hoi.model_kind (default: release.DATASET)")
    p.add_argument("-o", "--out", required=True)
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    args = p.parse_args(argv)
    for name in CHECKPOINTS:
        if getattr(args, name) is None:
            if args.checkpoints is None:
                p.error(f"--{name} or --checkpoints is needed")
            setattr(args, name, os.path.join(args.checkpoints, f"{name}.pth"))
    for side in ("right", "left"):
        attr = f"mano_{side}"
        if getattr(args, attr) is None and args.mano_dir:
            setattr(args, attr, os.path.join(args.mano_dir, f"MANO_{side.upper()}.pkl"))
    return args


def convert(args, command):
    if os.path.exists(args.out) and not args.force:
        raise SystemExit(f"convert: '{args.out}' exists (pass --force to replace it)")
    if args.hand_file and (args.mano_right or args.mano_left):
        raise SystemExit("convert: give MANO files or --hand-file, not both")
    meshes = {}
    for item in args.object_mesh:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise SystemExit(f"convert: --object-mesh expects NAME=FILE.obj, got '{item}'")
        meshes[name] = path
    names = args.objects.split(",") if args.objects else OBJECT_NAMES[args.dataset]
    if not names:
        raise SystemExit(f"convert: --dataset {args.dataset} has no built-in catalogue; pass --objects")
    if args.merges != "all" and not args.merges.isdigit():
        raise SystemExit(f"convert: --merges expects a count or 'all', got '{args.merges}'")
    for name in meshes:
        if name not in names:
            raise SystemExit(f"convert: --object-mesh names '{name}', which is not in the catalogue")
    inputs = [getattr(args, name) for name in CHECKPOINTS] + [args.clip, args.vocab]
    inputs += [p for p in (args.mano_right, args.mano_left, args.hand_file, args.manifest) if p] + list(meshes.values())
    for path in inputs:
        if not os.path.isfile(path):
            raise SystemExit(f"convert: input '{path}' does not exist")
    texthom_state = load_checkpoint(args.texthom)
    check_object_features(texthom_state, args.texthom, args.dataset)

    w = t2h_gguf.Writer(model_kind=args.kind or f"release.{args.dataset}", name=args.name or f"Text2HOI ({args.dataset})",
                        tool="weights_tools/convert.py", tool_version=CONVERTER_VERSION)
    for path in inputs:
        w.add_source(path)
    w.set_command(command)
    w.add_string("text2hoi.dataset.name", args.dataset)
    w.add_strings("text2hoi.objects.names", names)
    for name, path in meshes.items():
        vertices, triangles, top = read_obj(path)
        w.add_tensor(f"objects.{name}.vertices", vertices, "f32")
        w.add_tensor(f"objects.{name}.triangles", triangles, "i32")
        if top is not None:
            w.add_tensor(f"objects.{name}.top", top.astype(np.int32), "i32")
    geometry.export(w, args.dataset)

    text = clip.export(w, clip.load_state_dict(args.clip), dtype=args.dtype)
    clip.export_tokenizer(w, args.vocab, None if args.merges == "all" else int(args.merges))
    if args.manifest:
        with open(args.manifest) as f:  # stored as one compact line of JSON
            w.add_string("text2hoi.training.manifest", json.dumps(json.load(f), sort_keys=True, separators=(",", ":")))
    cvae.export(w, load_checkpoint(args.seq_cvae), prefix="seq_cvae", dtype=args.dtype)
    pointnet.export(w, load_checkpoint(args.pointfeat), dtype=args.dtype)
    cvae.export(w, load_checkpoint(args.contact_estimator), prefix="contact_estimator", dtype=args.dtype,
                text_dim=text["embed_dim"])
    texthom.export(w, texthom_state, dtype=args.dtype)
    diffusion.export(w)
    refiner.export(w, load_checkpoint(args.refiner), dtype=args.dtype)

    models = {side: read_mano_pkl(path) for side, path in (("right", args.mano_right), ("left", args.mano_left)) if path}
    if models:
        hand.export(w, models, dtype=args.dtype, flat_hand_mean=DATASET_FLAT_HAND_MEAN[args.dataset])
    if args.hand_file:
        copy_hand_layer(w, t2h_gguf.read(args.hand_file), DATASET_FLAT_HAND_MEAN.get(args.dataset))
    w.write(args.out)
    return args.out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    out = convert(args, " ".join(["weights_tools/convert.py"] + argv))
    print(f"convert: wrote {out} ({os.path.getsize(out)} bytes)")


if __name__ == "__main__":
    main()
