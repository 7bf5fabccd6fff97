"""The quality table of a text2hoi weight file on the synthetic held-out split (issue #4 section 5).

    /usr/bin/python3 weights_tools/evaluate_default.py --weights MODEL.t2h.gguf \\
        --cli BUILD/examples/text2hoi --data /tmp/synth_data_10k --count 20 [--steps K] [--sampler ddim] [--guidance S] \\
        [--json out.json]

Text metrics on every held-out prompt (the weight file's text stages in the reference
modules: exact, no diffusion); for the first --count items one ``text2hoi generate`` run
each (seed --seed + item; --mm-prompts of them with --mm-seeds seeds in all for
multimodality), read back from its JSON: physical metrics with and without the refiner
and on the ground truth, and the motion classifier's metrics (trained on the train split
on first use, cached in --cache); and the directed passes of evaluate/handover.py
(--pass-seeds seeds each, 0 = none): does the object go the way the prompt names and
change hands, against the first held-out passes. weights_tools/evaluate/ defines every
number; the table's footer repeats the definitions.
"""

import argparse
import json
import os
import platform
import shlex
import sys
import tempfile
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import t2h_gguf  # noqa: E402
from evaluate import classifier, denoising, generate, handover, motion, physical, table, text_metrics  # noqa: E402
from reference import load  # noqa: E402
from synth import dataset, hand as handlib, objects  # noqa: E402
from train import data as datalib, text_encoder  # noqa: E402


def machine():
    cpu = platform.processor()
    if os.path.exists("/proc/cpuinfo"):
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, torch {torch.__version__}"


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return None if isinstance(x, float) and np.isnan(x) else x


def _item_object(heldout, i):
    """synth.objects' model of held-out item i's object (SystemExit when the split's mesh is not it)."""
    obj = objects.make(str(heldout.a["category"][i]), int(heldout.a["size"][i]))
    if not np.allclose(heldout.object_mesh(int(heldout.a["object_index"][i]))[0], obj.vertices, atol=1e-6):
        raise SystemExit(f"{obj.name}: the split's mesh is not synth.objects' any more: regenerate the data")
    return obj


def _catalogue_object(catalogue, name, category):
    """synth.objects' model of the weight file's catalogue object ``name`` (one of the category's sizes)."""
    for size in range(objects.NUM_SIZES):
        obj = objects.make(category, size)
        if name in catalogue and catalogue[name].shape == obj.vertices.shape and np.allclose(catalogue[name], obj.vertices,
                                                                                             atol=1e-6):
            return obj
    raise SystemExit(f"the weight file's catalogue has no '{name}' that is a size of synth.objects' {category}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="the weight file to evaluate")
    ap.add_argument("--cli", required=True, help="the text2hoi binary (CMake target text2hoi_cli)")
    ap.add_argument("--data", required=True, help="heldout.npz and train.npz (synth/generate_dataset.py) are here")
    ap.add_argument("--count", type=int, default=20, help="held-out items to generate (default 20)")
    ap.add_argument("--steps", type=int, default=None, help="pass --steps K to the CLI (respaced sampling)")
    ap.add_argument("--sampler", default=None, help="pass --sampler S to the CLI (ddpm or ddim)")
    ap.add_argument("--guidance", type=float, default=None, help="pass --guidance S to the CLI (classifier-free guidance)")
    ap.add_argument("--precision", default=None, help="pass --precision P to the CLI (fp32 or bf16)")
    ap.add_argument("--seed", type=int, default=0, help="item i is generated with seed + i (default 0)")
    ap.add_argument("--processes", type=int, default=2, help="CLI runs at once (default 2)")
    ap.add_argument("--mm-prompts", type=int, default=2, help="items generated with several seeds (default 2)")
    ap.add_argument("--mm-seeds", type=int, default=3, help="seeds per multimodality item (default 3)")
    ap.add_argument("--pass-seeds", type=int, default=2, help="seeds of each directed pass prompt (evaluate/handover.py; "
                    "default 2, 0 = none)")
    ap.add_argument("--cache", default="/tmp/t2h_eval", help="where the motion classifier is cached")
    ap.add_argument("--work", default=None, help="keep the CLI's JSON files here (default: a temporary directory)")
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    start = time.time()
    timing, notes = {}, []

    heldout = dataset.load(os.path.join(args.data, "heldout.npz"))
    weights = t2h_gguf.read(args.weights)
    rotation = weights.value("text2hoi.dataset.object_rotation")
    fps = weights.value("text2hoi.dataset.fps") if "text2hoi.dataset.fps" in weights.metadata else 30
    hands = handlib.load_hands(args.weights)
    digest = handlib.hand_digest(args.weights)
    if digest != heldout.meta["hand_digest"]:
        notes.append("the weight file's hand layer is not the one the data was generated with")

    t = time.time()
    stages = text_metrics.load_text_stages(weights)
    predictions = [text_metrics.predict(stages, str(s), args.seed + i) for i, s in enumerate(heldout.a["text"])]
    timing["text"] = time.time() - t

    items = list(range(min(args.count, len(heldout))))
    t = time.time()
    models = load.load_models(weights)
    encoded = text_encoder.encode(models.clip, models.tokenizer, [str(heldout.a["text"][i]) for i in items])
    c_text = encoded.new_zeros(len(heldout), encoded.shape[1])  # only the evaluated items' rows are read
    c_text[items] = encoded
    probe = datalib.MotionData(heldout, c_text)
    batch = probe.batch(None, len(items), idx=items)
    denoiser = denoising.x0_errors(models.texthom, models.schedule, batch,
                                   denoising.condition_of(models.pointfeat, probe, batch))
    timing["denoiser"] = time.time() - t
    mm_items = items[:args.mm_prompts] if args.mm_seeds > 1 else []
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or tmp
        os.makedirs(work, exist_ok=True)
        objs = generate.ObjectArguments(args.weights, heldout, work)
        path = lambda i, m: os.path.join(work, f"item{i:04d}_seed{m}.json")  # noqa: E731
        runs = {(i, m): generate.Run(str(heldout.a["text"][i]), objs.argument(int(heldout.a["object_index"][i])),
                                     args.seed + m * len(heldout) + i, path(i, m), objs.options(int(heldout.a["object_index"][i])))
                for i in items for m in range(args.mm_seeds if i in mm_items else 1)}
        passes = handover.directed_passes()
        runs.update({("pass", j, m): generate.Run(text, name, args.seed + m, os.path.join(work, f"pass{j:02d}_seed{m}.json"))
                     for j, (text, name, _, _) in enumerate(passes) for m in range(args.pass_seeds)})
        t = time.time()
        options = ["--steps", str(args.steps)] if args.steps else []
        options += ["--sampler", args.sampler] if args.sampler else []
        options += ["--guidance", str(args.guidance)] if args.guidance is not None else []
        options += ["--precision", args.precision] if args.precision else []
        options += ["--threads", "1"] if args.processes > 1 else []  # the processes share the CPUs
        seconds = generate.run_all(args.cli, args.weights, list(runs.values()), args.processes, options)
        timing["generation"] = time.time() - t
        timing["per run"] = float(np.mean(seconds)) if seconds else 0.0
        gens = {key: motion.read_generation(run.json) for key, run in runs.items()}

    t = time.time()
    frames = {key: [] for key, _ in table.ROWS}
    feats = {key: [] for key, _ in table.ROWS}
    hands_key = {"settled": "params", "refined": "refined", "coarse": "coarse"}  # the JSON's final, refined, sampler hands
    groups = {row: [] for row in hands_key}  # multimodality: per prompt, the features of each seed
    agree = 0
    for i in items:
        gen = gens[i, 0]
        agree += (gen["hand_type"], gen["frames"]) == (predictions[i][0], predictions[i][2])
        obj = _item_object(heldout, i)
        points, top = heldout.object_points(i)
        names = motion.labels(heldout, i)
        seqs = {row: motion.from_generation(gen, hands, rotation, names, key) for row, key in hands_key.items()}
        seqs["ground_truth"] = motion.from_dataset(heldout, i, hands)
        for key, seq in seqs.items():
            frames[key].append(physical.sequence_frames(seq, obj, hands, points, top, fps))
            feats[key].append(classifier.features(seq, hands))
        if i in mm_items:
            for row, key in hands_key.items():
                groups[row].append([classifier.features(motion.from_generation(gens[i, m], hands, rotation, names,
                                                                               key), hands)
                                    for m in range(args.mm_seeds)])
    timing["metrics"] = time.time() - t

    t = time.time()
    pass_rows = {}
    if args.pass_seeds:
        pass_items = np.flatnonzero(heldout.a["verb"] == "pass")[:len(passes) * args.pass_seeds]
        pass_rows["ground_truth"] = [handover.read(motion.from_dataset(heldout, i, hands), _item_object(heldout, i),
                                                   hands, str(heldout.a["first_hand"][i])) for i in pass_items]
        for j, (_, name, category, first) in enumerate(passes):
            obj = _catalogue_object(dict(objs.catalogue), name, category)
            for m in range(args.pass_seeds):
                for row, key in hands_key.items():
                    seq = motion.from_generation(gens["pass", j, m], hands, rotation, ("pass", category, obj.size), key)
                    pass_rows.setdefault(row, []).append(handover.read(seq, obj, hands, first))
    timing["passes"] = time.time() - t

    t = time.time()
    model, model_path = classifier.load_or_train(os.path.join(args.data, "train.npz"), hands, digest, args.cache,
                                                 log=lambda s: print(s, file=sys.stderr, flush=True))
    all_feats, all_verbs, all_types = classifier.split_features(heldout, hands)
    reference = classifier.embed(model, all_feats)[0]
    verbs, types = [all_verbs[i] for i in items], [all_types[i] for i in items]
    rng = np.random.default_rng(args.seed)
    rows = {key: table.classifier_row(model, feats[key], verbs, types, reference, rng, groups.get(key))
            for key, _ in table.ROWS if feats[key]}
    rows["ground_truth_all"] = table.classifier_row(model, all_feats, all_verbs, all_types, reference, rng)
    rows["ground_truth_all"]["fid"] = float("nan")  # against itself
    timing["classifier"] = time.time() - t
    timing["total"] = time.time() - start

    report = {
        "model": weights.value("general.name"), "weights": os.path.abspath(args.weights), "machine": machine(),
        "command": " ".join(shlex.quote(a) for a in [sys.executable] + sys.argv),
        "data": os.path.abspath(args.data), "heldout": len(heldout), "items": len(items), "seed": args.seed,
        "steps": f"{args.steps or weights.value('text2hoi.diffusion.steps')} ({args.sampler or 'default'} sampler"
                 f"{'' if args.guidance is None else f', guidance {args.guidance:g}'})",
        "text_agreement": f"{agree}/{len(items)} items (hand type and length)",
        "text": table.text_row(heldout, predictions, stages.object_names),
        "physical": {key: physical.summarize(frames[key]) for key, _ in table.ROWS if frames[key]},
        "denoiser": denoiser,
        "passes": dict({row: handover.summarize(r) for row, r in pass_rows.items()}, seeds=args.pass_seeds,
                       timelines={row: [r["timeline"] for r in rs] for row, rs in pass_rows.items()}) if pass_rows else None,
        "classifier": dict(rows, file=model_path), "timing_s": timing, "notes": notes}
    report["targets"] = table.targets(report)
    print(table.format_table(report))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(_json_safe(report), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
