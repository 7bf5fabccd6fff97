"""The figures of constrained and composed generation (issue #34), from the CLI.

    /usr/bin/python3 bench/constraints.py --cli build/examples/text2hoi \\
        [--weights models/text2hoi-default.t2h.gguf] [--paper PAPER.t2h.gguf] [--steps 50] [--seeds 3] [--json out.json]

A benchmark, not a test: it prints a table and checks nothing. For each weight file:

* keyframes: object paths (3 sparse keyframes lifting the object 18 cm; a whole path on
  every frame, an arc 15 cm high) on the catalogue's objects, with holding and settling and without: the
  object's largest distance from a keyframe at the end, and (the default's catalogue) the
  plausibility rules of weights_tools/evaluate/plausibility.py on the whole motion:
  floating frames, frames below the table, the share of off-table frames gripped.
* seams: three-prompt sequences (--then) and continuations: the largest frame-to-frame step
  and the jerk (third difference of position, m/frame^3) of the object and the wrists in
  the 5 frames either side of each seam, against the same inside the segments.
* cost: the diffusion's milliseconds per step (the JSON's timings) with no constraints,
  with a whole path (1 pass) and with 3 resampling passes, same prompt, seed and length
  (medians of --repeats).
The paper-size file (--paper, e.g. from weights_tools/random_model.py --size paper) has
untrained networks and no meshes: only the keyframe error and the cost are measured on it,
on the mesh --paper-object.
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile

import numpy as np

TOOLS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "weights_tools")
sys.path.insert(0, TOOLS)
import t2h_gguf  # noqa: E402
from evaluate import motion, plausibility as rules  # noqa: E402
from evaluate_plausibility import catalogue_shapes  # noqa: E402
from synth import hand as handlib  # noqa: E402

PATH_PROMPTS = [("Lift the mug with your right hand.", "mug"), ("Pick up the bottle with your left hand.", "bottle"),
                ("Raise the can with both hands.", "can")]
SEQUENCES = [["Pick up the mug.", "Pour from the mug.", "Put the mug down."],
             ["Pick up the bottle with your left hand.", "Shake the bottle.", "Put the bottle down."],
             ["Lift the box with both hands.", "Pass the box from the left hand to the right hand."]]


def run(cli, args):
    p = subprocess.run([cli, "generate", *args, "--quiet", "--force"], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"constraints bench: {' '.join(args[:3])}: {p.stderr.strip()}")
    return p


def sparse_path(frames, up):
    """Three keyframes: on the table, lifted 18 cm, put down 12 cm aside."""
    lift = [0.0, 0.0, 0.0]
    lift[up] = 0.18
    aside = [0.0, 0.0, 0.0]
    aside[0] = -0.12
    return {"object": [{"frame": 0, "position": [0, 0, 0]}, {"frame": frames // 2, "position": lift},
                       {"frame": frames - 1, "position": aside}]}


def whole_path(frames, up):
    keys = []
    for f in range(frames):
        s = f / (frames - 1)
        p = [-0.12 * s, 0.0, 0.0]
        p[up] += 0.15 * np.sin(np.pi * s)
        keys.append({"frame": f, "position": [float(v) for v in p]})
    return {"object": keys}


def keyframe_error(doc, path):
    params = doc["object"]["params"]
    return max(max(abs(a - b) for a, b in zip(params[k["frame"]][:3], k["position"])) for k in path["object"])


def wrists(doc):
    return [np.asarray(doc[s]["params"], dtype=np.float64)[:, :3] for s in ("left", "right") if s in doc]


def seam_figures(tracks, seams, frames):
    """(largest step near seams, largest step inside, jerk near seams, jerk inside) over tracks [frames, 3]."""
    near = np.zeros(frames, bool)
    for s in seams:
        near[max(0, s - 5):min(frames, s + 6)] = True
    out = [0.0, 0.0, 0.0, 0.0]
    for x in tracks:
        step = np.linalg.norm(np.diff(x, axis=0), axis=1)       # step[f] between f and f + 1
        jerk = np.linalg.norm(np.diff(x, n=3, axis=0), axis=1)  # jerk[f] over f … f + 3
        step_near, jerk_near = near[1:], near[3:] | near[:-3]
        out[0] = max(out[0], float(step[step_near].max(initial=0)))
        out[1] = max(out[1], float(step[~step_near].max(initial=0)))
        out[2] = max(out[2], float(np.median(jerk[jerk_near])) if jerk_near.any() else 0)
        out[3] = max(out[3], float(np.median(jerk[~jerk_near])) if (~jerk_near).any() else 0)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cli", required=True)
    p.add_argument("--weights", default=os.path.join(TOOLS, "..", "models", "text2hoi-default.t2h.gguf"))
    p.add_argument("--paper", help="a paper-size weight file (random weights) for the keyframe error and the cost")
    p.add_argument("--paper-object", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "data", "box.obj"))
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json")
    args = p.parse_args(argv)
    work = tempfile.mkdtemp(prefix="t2h_constraints_")
    quick = ["--steps", str(args.steps), "--sampler", "ddim", "--threads", "2"]
    weights = t2h_gguf.read(args.weights)
    up = 2 if weights.value("text2hoi.dataset.up_axis") == "z" else 1
    shapes = catalogue_shapes(weights)
    hands = handlib.load_hands(args.weights)
    rotation = weights.value("text2hoi.dataset.object_rotation")
    report = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs", "steps": args.steps}

    # Keyframes.
    rows = []
    for prompt, obj in PATH_PROMPTS:
        for seed in range(args.seeds):
            for kind, make in (("sparse", sparse_path), ("whole", whole_path)):
                path = make(90, up)
                path_file = os.path.join(work, f"path_{kind}.json")
                json.dump(path, open(path_file, "w"))
                for settle in (True, False):
                    out = os.path.join(work, "k.json")
                    run(args.cli, [prompt, "--object", obj, "--seed", str(seed), "--frames", "90", *quick, "--object-path", path_file,
                                   "--out", os.path.join(work, "k.glb"), "--json", out] + ([] if settle else ["--no-settle"]))
                    doc = json.load(open(out))
                    row = {"prompt": prompt, "seed": seed, "path": kind, "settle": settle, "error_m": keyframe_error(doc, path)}
                    if settle:
                        seq = motion.from_generation(doc, hands, rotation, ("", "", 0))
                        scored = rules.score(seq, shapes[obj][0], hands)
                        frames = scored["frames"]
                        row.update(floating=float(frames["floating"].mean()), below=float(frames["below_support"].mean()),
                                   held=scored["held_share"])
                    rows.append(row)
    report["keyframes"] = rows
    print(f"keyframes ({args.steps} DDIM steps, {args.seeds} seeds, {len(PATH_PROMPTS)} prompts, 90 frames; default model):")
    for kind in ("sparse", "whole"):
        for settle in (True, False):
            sel = [r for r in rows if r["path"] == kind and r["settle"] == settle]
            line = f"  {kind:6s} path, {'settled' if settle else 'raw    '}: largest keyframe error {max(r['error_m'] for r in sel) * 1e3:.2g} mm"
            if settle:
                line += (f"; floating {100 * statistics.mean(r['floating'] for r in sel):.1f} % of frames, below the table "
                         f"{100 * statistics.mean(r['below'] for r in sel):.1f} %, off-table frames gripped {100 * statistics.mean(r['held'] for r in sel):.0f} %")
            print(line)

    # Seams.
    seam_rows = []
    for prompts in SEQUENCES:
        for seed in range(args.seeds):
            out = os.path.join(work, "s.json")
            then = [a for t in prompts[1:] for a in ("--then", t)]
            run(args.cli, [prompts[0], *then, "--seed", str(seed), *quick, "--out", os.path.join(work, "s.glb"), "--json", out])
            doc = json.load(open(out))
            seams = [s["first_frame"] + 10 for s in doc["segments"][1:]]
            obj = np.asarray(doc["object"]["params"], dtype=np.float64)[:, :3]
            figures = seam_figures([obj] + wrists(doc), seams, doc["frames"])
            seam_rows.append({"prompts": prompts, "seed": seed, "step_near": figures[0], "step_inside": figures[1],
                              "jerk_near": figures[2], "jerk_inside": figures[3]})
    report["seams"] = seam_rows
    print(f"seams ({len(SEQUENCES)} sequences × {args.seeds} seeds, overlap 10; object and wrists, ±5 frames of each seam):")
    print(f"  largest step near a seam / inside the segments: {max(r['step_near'] for r in seam_rows) * 1e3:.1f} / "
          f"{max(r['step_inside'] for r in seam_rows) * 1e3:.1f} mm; sequences whose seam step exceeds their inside step: "
          f"{sum(r['step_near'] > r['step_inside'] for r in seam_rows)} of {len(seam_rows)}")
    ratios = [r["jerk_near"] / r["jerk_inside"] for r in seam_rows if r["jerk_inside"] > 0]
    print(f"  median jerk near seams / inside: {statistics.median(ratios):.2f} (median over sequences), largest {max(ratios):.2f}")

    # Cost.
    def per_step(weights_file, object_args, constraints):
        times = []
        for _ in range(args.repeats):
            out = os.path.join(work, "c.json")
            run(args.cli, ["Lift it.", "--weights", weights_file, *object_args, "--frames", "90", *quick, *constraints,
                           "--out", os.path.join(work, "c.glb"), "--json", out])
            times.append(json.load(open(out))["timings_ms"]["diffusion"] / args.steps)
        return statistics.median(times)

    files = [("default", args.weights, ["--object", "mug"])]
    if args.paper:
        files.append(("paper-size random", args.paper, ["--object", args.paper_object]))
    path_file = os.path.join(work, "whole.json")
    json.dump(whole_path(90, up), open(path_file, "w"))
    cost = {}
    print(f"cost (diffusion ms per step, 90 frames, medians of {args.repeats}; {report['machine']}):")
    for name, file, obj in files:
        plain = per_step(file, obj, [])
        one = per_step(file, obj, ["--object-path", path_file])
        three = per_step(file, obj, ["--object-path", path_file, "--resample", "3"])
        cost[name] = {"plain": plain, "path": one, "resample3": three}
        print(f"  {name}: plain {plain:.2f}, whole path {one:.2f} ({100 * (one / plain - 1):+.1f} %), 3 passes {three:.2f} ({three / plain:.2f}×)")
        if name != "default":
            out = os.path.join(work, "p.json")
            run(args.cli, ["Lift it.", "--weights", file, *obj, "--frames", "90", *quick, "--object-path", path_file, "--out",
                           os.path.join(work, "p.glb"), "--json", out])
            print(f"  {name}: largest keyframe error {keyframe_error(json.load(open(out)), whole_path(90, up)) * 1e3:.2g} mm")
    report["cost"] = cost
    if args.json:
        json.dump(report, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
