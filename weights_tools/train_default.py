"""Train the embedded default model from nothing, on this machine's CPU, in one command.

    /usr/bin/python3 weights_tools/train_default.py --work /tmp/t2h_train -o models/text2hoi-default.t2h.gguf

Runs, each stage resumable (stop it any time and run the same command again; a finished
stage is skipped, a running one continues from its last snapshot, to the same result):

  1. data      weights_tools/synth/generate_dataset.py (procedural objects, grasps, 9 verbs x
               right / left / both, prompts) -> WORK/data/{train,heldout}.npz
  2. bpe       a byte-level BPE vocabulary learned from the prompts (train/bpe.py)
  3. text      CLIP's text tower architecture on it (train/text_encoder.py)
  4. length    the length CVAE; 5. contact: PointNet + the contact CVAE (train/cvaes.py)
  6. motion    the diffusion transformer: a warm-up on direction-naming passes, the denoising
               phase, its calming phase, its hand heads refit (train/motion.py)
  7. refiner   the hand refiner on motion sampled by the diffusion model (train/refine.py)
  8. export    the release's checkpoint files -> weights_tools/convert.py (--dataset synth)
               with the open hand, the object catalogue (one mesh per category) and the
               manifest (command, seed, sizes, steps, losses, timings, machine), which is
               stored in the file's metadata (text2hoi.training.manifest) and beside it
               (OUT.manifest.json).

--stages-from FILE takes stages 3-6 (text, length, contact, motion) from a weight file this
script made (with its vocabulary; the data must come out of the same seed and size) and
trains the refiner alone on them; the manifest keeps the file's records of those stages.
With --retrain-motion the motion stage is trained anew as well; with --refit-heads the
file's motion stage keeps its encoder and has its hand heads refit (the last phase of its
training) before the refiner trains on it. --bfloat16 runs the motion
stage's encoder matmuls in bfloat16 (1.85x faster steps with AVX512-BF16; not the shipped recipe).

--size smoke trains tiny networks for a few steps on a tiny dataset (the test of this
script); --size default is the shipped model. Networks train with torch on CPU
(torch.set_num_threads(--threads)); install libopenblas0-openmp first (scripts/setup.sh).
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np
import torch

TOOLS = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, TOOLS)
import random_model  # noqa: E402
import t2h_gguf  # noqa: E402
from reference import load  # noqa: E402
from reference.clip_tokenizer import ClipTokenizer, read_bpe_file  # noqa: E402
from reference.pipeline import HAND_PROMPTS  # noqa: E402
from synth import dataset, hand as handlib, objects  # noqa: E402
from train import bpe, cvaes, data as datalib, kinematics, loop, motion, refine, text_encoder  # noqa: E402

SIZES = {
    # Sized for about 85 minutes on 2 cores with --bfloat16 (data 3.6, text 3, length 0.3, contact 2.9;
    # motion 1.3 warm-up + 42 + 3.2 calming + 1 head refit, refiner 26): the diffusion transformer gets most of it.
    "default": dict(count=10000, text_width=256, text_layers=4, embed_dim=256, text_steps=500, text_batch=128,
                    length_steps=3000, length_batch=256, contact_steps=300, contact_batch=16,
                    d=192, layers=4, ffn=384, heads=4, warm_steps=100, motion_steps=1800, motion_batch=32,
                    calm_steps=150, head_batches=48, rd=128, rlayers=2, rffn=256, refiner_steps=1200, refiner_batch=8),
    "smoke": dict(count=120, text_width=64, text_layers=1, embed_dim=32, text_steps=3, text_batch=8,
                  length_steps=3, length_batch=8, contact_steps=3, contact_batch=2,
                  d=32, layers=1, ffn=64, heads=2, warm_steps=2, motion_steps=3, motion_batch=4,
                  calm_steps=2, head_batches=2, rd=32, rlayers=1, rffn=64, refiner_steps=3, refiner_batch=2),
}
SHIPPED_SIZE = 3  # the catalogue's mesh of each category: a training size (objects.HELDOUT_SIZES are 2, 5)


def catalogue_name(category):
    return "lidded box" if category == "lidbox" else category


def stage_data(work, size, seed):
    out = os.path.join(work, "data")
    if all(os.path.exists(os.path.join(out, f"{s}.npz")) for s in ("train", "heldout")):
        loop.log("data", f"{out} exists, kept")
    else:
        subprocess.run([sys.executable, os.path.join(TOOLS, "synth", "generate_dataset.py"), "--seed", str(seed),
                        "--count", str(size["count"]), "--out", out], check=True)
    train, heldout = dataset.load(os.path.join(out, "train.npz")), dataset.load(os.path.join(out, "heldout.npz"))
    made = (train.meta.get("seed"), len(train) + len(heldout))
    if made != (seed, size["count"]):
        raise SystemExit(f"train_default: {out} holds {made[1]} sequences of seed {made[0]}, this run wants "
                         f"{size['count']} of seed {seed}: use a new --work folder")
    return train, heldout


def stage_bpe(work, train, catalogue, seed, source=None):
    """The vocabulary: learned here, or the one of the weight file ``source`` (--stages-from),
    whose text encoder was trained on it."""
    path = os.path.join(work, "bpe.txt.gz")
    if not os.path.exists(path):
        if source is not None:
            merges = source.value("tokenizer.ggml.merges")
        else:
            pool = text_encoder.draw_prompts(np.random.default_rng([seed, 7]), 20000, catalogue)
            corpus = [str(t) for t in train.a["text"]] + [p[0] for p in pool] + list(HAND_PROMPTS)
            corpus += [text_encoder.OBJECT_PROMPT.format(name) for name, _ in catalogue]
            merges = bpe.learn(corpus, max_merges=8000)
        bpe.write(path, merges)
    tokenizer = ClipTokenizer(*read_bpe_file(path, None))
    loop.log("bpe", f"{len(tokenizer.tokens)} tokens")
    return path, tokenizer


def write_catalogue(work, train, catalogue):
    """One OBJ per catalogue name (the top part of an articulated object as group "top")."""
    paths = {}
    for name, category in catalogue:
        verts, faces, part = train.object_mesh(dataset.object_index(category, SHIPPED_SIZE))
        path = os.path.join(work, "catalogue", f"{category}.obj")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        random_model.write_obj(path, verts, faces, part)
        paths[name] = path
    return paths


def train_stages(work, size, seed, tokenizer, catalogue, train):
    """Stages 3-5 trained here: (clip, length CVAE, PointNet, contact CVAE, data, records)."""
    clip = text_encoder.build(len(tokenizer.tokens), size["text_width"], size["text_layers"], size["embed_dim"])
    records = {"text_encoder": text_encoder.train(work, clip, tokenizer, catalogue, size["text_steps"],
                                                  size["text_batch"], seed)}
    data = datalib.MotionData(train, text_encoder.encode(clip.eval(), tokenizer, [str(t) for t in train.a["text"]]))
    length_model, records["seq_cvae"] = cvaes.train_length(work, data, size["length_steps"], size["length_batch"], seed)
    pointfeat, contact, records["contact"] = cvaes.train_contact(work, data, size["contact_steps"],
                                                                 size["contact_batch"], seed)
    return clip, length_model, pointfeat, contact, data, records


def train_motion(work, size, seed, data, global_feat, hands, bfloat16=False):
    """Stage 6, the diffusion transformer, in its four phases (train/motion.py): (network,
    {stage: record}). The network trains on c_text with its direction component amplified
    and takes c_text as it is once that is folded into its weights; its hand heads are
    refit after that, on c_text as it is."""
    texthom = motion.build(size["d"], size["layers"], size["ffn"], size["heads"], size["embed_dim"])
    axis, directed = motion.direction_axis(data)
    records = {}
    trained_on = data
    if axis is not None:
        trained_on = motion.amplified(data, axis)
        records["texthom_warm"] = motion.warm(work, texthom, trained_on, global_feat, directed, size["warm_steps"],
                                              size["motion_batch"], seed, bfloat16=bfloat16)
    else:
        loop.log("texthom_warm", "the data names no pass direction both ways: no warm-up, no direction term")
    for stage, steps, calm in (("texthom", "motion_steps", False), ("texthom_calm", "calm_steps", True)):
        records[stage] = motion.train(work, texthom, trained_on, global_feat, hands, size[steps], size["motion_batch"],
                                      seed, calm=calm, bfloat16=bfloat16, directed=directed)
    if axis is not None:
        motion.fold_amplification(texthom, axis)
    records["texthom_heads"] = refit_heads(texthom, size, seed, data, global_feat)
    return texthom, records


def refit_heads(texthom, size, seed, data, global_feat):
    return motion.refit_heads(texthom, data, global_feat, size["head_batches"], size["motion_batch"], seed)


def read_stages_file(path):
    """The --stages-from file, read; SystemExit naming what is wrong with it."""
    try:
        file = t2h_gguf.read(path)
    except (OSError, t2h_gguf.FormatError) as e:
        raise SystemExit(f"train_default: --stages-from '{path}': {e}")
    if "text2hoi.training.manifest" not in file.metadata:
        raise SystemExit(f"train_default: '{path}' was not made by this script (it has no text2hoi.training.manifest)")
    return file


def stages_from_file(file, path, tokenizer, train):
    """Stages 3-6 read from a weight file of this script (read by t2h_gguf.read from ``path``),
    with its manifest's records of them."""
    if list(file.value("tokenizer.ggml.tokens")) != list(tokenizer.tokens):
        raise SystemExit(f"train_default: '{path}' has another vocabulary than the work directory's bpe.txt.gz "
                         "(a work directory of another run?)")
    models = load.load_models(file)
    old = json.loads(file.value("text2hoi.training.manifest"))
    stages = ("text_encoder", "seq_cvae", "contact", "texthom_warm", "texthom", "texthom_calm", "texthom_heads")
    records = {k: dict(old["stages"][k], taken_from=os.path.basename(path)) for k in stages if k in old["stages"]}
    # Where those stages were trained: the file's own run (and any it was taken from).
    records["origin"] = {k: old[k] for k in ("command", "date", "machine", "stages_from") if k in old}
    data = datalib.MotionData(train, text_encoder.encode(models.clip, tokenizer, [str(t) for t in train.a["text"]]))
    return models.clip, models.seq_cvae, models.pointfeat, models.contact, models.texthom, data, records


def hands_of(hand_path):
    hand_file = t2h_gguf.read(hand_path)
    return {side: kinematics.TorchHand(hand_file, side) for side in ("left", "right")}


def loaded_blas():
    """The BLAS library this process runs on. Debian's torch is built against the generic
    libblas.so.3, which the alternatives system points at OpenBLAS when it is installed, so
    the build's BLAS_INFO ("generic") does not say which one did the work."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "blas" in line.split("/")[-1]}
    except OSError:
        paths = set()
    real = sorted({os.path.realpath(p) for p in paths})
    return ", ".join(real) if real else "unknown"


def machine():
    return {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "torch": torch.__version__, "threads": torch.get_num_threads(),
            "blas": loaded_blas()}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--work", required=True, help="working directory (data, snapshots, checkpoints); reused on resume")
    p.add_argument("-o", "--out", required=True, help="the weight file to write")
    p.add_argument("--size", choices=sorted(SIZES), default="default")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    p.add_argument("--stages-from", metavar="FILE", help="take the text, length, contact and motion stages from this "
                   "weight file (made by this script) and train the refiner alone")
    p.add_argument("--retrain-motion", action="store_true", help="with --stages-from: train the motion stage anew "
                   "too (only text, length and contact come from FILE)")
    p.add_argument("--refit-heads", action="store_true", help="with --stages-from: refit the hand heads of the "
                   "file's motion stage (its training's last phase) before the refiner trains")
    p.add_argument("--bfloat16", action="store_true", help="run the motion stage's encoder matmuls in bfloat16: "
                   "its steps 1.85x faster on a CPU with AVX512-BF16 (not the shipped file's recipe; "
                   "models/QUALITY.md)")
    args = p.parse_args(argv)
    if args.retrain_motion and not args.stages_from:
        raise SystemExit("train_default: --retrain-motion needs --stages-from FILE (without it every stage is "
                         "trained)")
    if args.refit_heads and (not args.stages_from or args.retrain_motion):
        raise SystemExit("train_default: --refit-heads is for the motion stage of --stages-from FILE (a motion stage "
                         "trained here, --retrain-motion or none, has its heads refit anyway)")
    if args.bfloat16 and args.stages_from and not args.retrain_motion:
        raise SystemExit("train_default: --bfloat16 is the motion stage's training, which --stages-from FILE alone "
                         "does not run (add --retrain-motion)")
    if os.path.exists(args.out) and not args.force:
        raise SystemExit(f"train_default: '{args.out}' exists (pass --force to replace it)")
    source = read_stages_file(args.stages_from) if args.stages_from else None
    torch.set_num_threads(args.threads)
    # Denormal floats are slow on x86: the motion stage's first steps took 6.9 s each, 3.1 flushed to zero.
    torch.set_flush_denormal(True)
    size = SIZES[args.size]
    work = args.work
    os.makedirs(work, exist_ok=True)
    t_start = time.time()
    train, heldout = stage_data(work, size, args.seed)
    catalogue = [(catalogue_name(c), c) for c in objects.CATEGORIES]
    vocab, tokenizer = stage_bpe(work, train, catalogue, args.seed, source)

    origin, texthom = None, None
    if args.stages_from:
        clip, length_model, pointfeat, contact, texthom, data, records = stages_from_file(source, args.stages_from,
                                                                                          tokenizer, train)
        origin = dict(records.pop("origin"), file=os.path.basename(args.stages_from))
    else:
        clip, length_model, pointfeat, contact, data, records = train_stages(work, size, args.seed, tokenizer,
                                                                             catalogue, train)
    hand_path = handlib.default_hand_path()
    global_feat, hands = motion.global_features(pointfeat, data.objects), hands_of(hand_path)
    if texthom is None or args.retrain_motion:
        texthom, motion_records = train_motion(work, size, args.seed, data, global_feat, hands, args.bfloat16)
        records.update(motion_records)
    elif args.refit_heads:
        records["texthom_heads"] = refit_heads(texthom, size, args.seed, data, global_feat)
    refiner = refine.build(size["rd"], size["rlayers"], size["rffn"], size["heads"], data.objects.points.shape[1])
    records["refiner"] = refine.train(work, refiner, texthom.eval(), data, global_feat, hands,
                                      size["refiner_steps"], size["refiner_batch"], args.seed)

    # Export: the release's checkpoint files, then the converter.
    ckpt = os.path.join(work, "checkpoints")
    os.makedirs(ckpt, exist_ok=True)
    for name, net in (("texthom", texthom), ("refiner", refiner), ("seq_cvae", length_model),
                      ("pointfeat", pointfeat), ("contact_estimator", contact)):
        torch.save({"model": net.eval().state_dict()}, os.path.join(ckpt, f"{name}.pth"))
    clip_path = os.path.join(work, "clip_text.pt")
    torch.save(clip.state_dict(), clip_path)
    meshes = write_catalogue(work, train, catalogue)
    command = " ".join(["weights_tools/train_default.py"] + argv)
    timings = {"data": round(sum(heldout.meta["timing"].values()), 1)}  # the generator's, written last with the held-out split
    timings.update({stage: r["seconds"] for stage, r in records.items()})
    manifest = {
        "model": "text2hoi embedded default", "command": command, "seed": args.seed, "size": args.size,
        "sizes": size, "dataset": {"train": len(train), "heldout": len(heldout), "meta": train.meta},
        "catalogue": {name: f"{category} size {SHIPPED_SIZE}" for name, category in catalogue},
        "stages": {k: {kk: vv for kk, vv in r.items() if kk != "history"} | {"history": r["history"][-40:]}
                   for k, r in records.items()},
        # Seconds of work, summed over every sitting of a resumed run (the stages keep
        # theirs; the data's are in its files); this_run_s is the last sitting alone.
        "timings_s": timings, "total_s": round(sum(timings.values()), 1), "this_run_s": round(time.time() - t_start, 1),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "losses": {"motion": motion.RECIPE,
                   "refiner": refine.RECIPE, "contact": "BCE + Dice + 1e-3 KL",
                   "length": "MSE + 1e-3 KL", "text": "hand and object lookup cross-entropy + verb + direction heads"},
    }
    if origin:
        manifest["stages_from"] = origin
    manifest_path = os.path.join(work, "manifest.json")
    with open(manifest_path, "w") as f:
        json.dump(manifest, f, indent=1, sort_keys=True)
    convert = [sys.executable, os.path.join(TOOLS, "convert.py"), "--dataset", "synth", "--checkpoints", ckpt,
               "--clip", clip_path, "--vocab", vocab, "--merges", "all", "--hand-file", hand_path,
               "--objects", ",".join(name for name, _ in catalogue), "--manifest", manifest_path,
               "--name", "text2hoi embedded default" + ("" if args.size == "default" else f" ({args.size})"),
               "--kind", f"embedded_default.{args.size}",
               "--dtype", "f16", "-o", args.out]
    convert += [f"--object-mesh={name}={path}" for name, path in meshes.items()] + (["--force"] if args.force else [])
    subprocess.run(convert, check=True)
    with open(args.out + ".manifest.json", "w") as f:
        json.dump(manifest, f, indent=1, sort_keys=True)
    loop.log("export", f"wrote {args.out} ({os.path.getsize(args.out) / 1e6:.1f} MB); {manifest['total_s']:.0f} s of "
                       f"training in all, {manifest['this_run_s']:.0f} s in this sitting")


# glibc hands freed blocks above its thresholds back to the kernel, so every training
# step faults its large activations in again, page by page; on this project's 2-core VMs
# that made motion steps 2.7x slower (8 steps of 51-150 frames: 65 s, 24 s with these).
# glibc reads them when the process starts, hence the re-run.
RESIDENT_HEAP = {"MALLOC_MMAP_THRESHOLD_": str(1 << 32), "MALLOC_TRIM_THRESHOLD_": str(1 << 36)}


def with_resident_heap():
    """Run this script again with RESIDENT_HEAP in its environment (once)."""
    if any(os.environ.get(k) != v for k, v in RESIDENT_HEAP.items()):
        os.execve(sys.executable, [sys.executable, os.path.abspath(__file__)] + sys.argv[1:],
                  dict(os.environ, **RESIDENT_HEAP))


if __name__ == "__main__":
    with_resident_heap()
    try:
        main()
    except loop.StageMismatch as mismatch:
        raise SystemExit(f"train_default: {mismatch}")
