"""The plausibility table (issue #32): what a person watching sees, generated beside the ground truth.

    /usr/bin/python3 weights_tools/evaluate_plausibility.py --weights models/text2hoi-default.t2h.gguf \\
        --cli build/examples/text2hoi --data /tmp/synth_data_10k [--seeds 2] [--steps 50 --sampler ddim] \\
        [--subset ci|foreign] [--gt-per-verb N] [--json out.json] [--work DIR]

Every prompt of evaluate/plausibility_prompts.py (seeds 0 .. --seeds - 1) runs through the
CLI, which picks the object from the text; every foreign mesh of evaluate/foreign_meshes.py
runs twice with its prompt, as the raw file (with the --up or --units a user states for it:
ForeignMesh.stated) and as its placed-by-hand twin (with --up z
where the CLI has that option). Each result (the JSON's output hands, posed with the weight
file's hand layer; the mesh as the JSON's object.placement put it, identity when absent)
and the held-out ground truth of --data (every sequence, or the first --gt-per-verb of each
verb) are scored with evaluate/plausibility.py's rules, which its docstring defines.

Checks, each of which can fail (exit status 1, closing line "plausibility: N passed, N
failed"): every JSON well formed (keys, shapes, finite numbers, a placement that is a
scaled rotation), our hand layer giving the JSON's joints, the JSON's object points on the
mesh as we place it, and the ground truth passing its verb's signature on >= 95 % of its
sequences of each verb.

--subset ci: CI_PROMPTS and CI_FOREIGN of plausibility_prompts.py, 1 seed, 20 DDIM steps
(unless --seeds / --steps / --sampler say otherwise) and 3 ground-truth sequences a verb:
under 3 minutes on 2 cores, e.g. on the smoke dataset tests/CMakeLists.txt's
train_default_smoke makes (--data BUILD/tests/fixtures/train_smoke/data). --subset
foreign: the foreign meshes alone (and 3 ground-truth sequences a verb), for work on the
CLI's mesh placement.
"""

import argparse
import json
import multiprocessing
import os
import shlex
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import t2h_gguf  # noqa: E402
from evaluate import foreign_meshes, generate, motion, plausibility as rules, plausibility_prompts  # noqa: E402
from evaluate_default import _catalogue_object, _item_object, _json_safe, machine  # noqa: E402
from render_generation import catalogue_mesh  # noqa: E402
from synth import dataset, hand as handlib, interactions  # noqa: E402

GT_PASS = 0.95        # the ground truth's least share passing its verb's signature
POINTS_ON_MESH = 1e-4  # the JSON's object points within this share of the mesh's size (+ 10 um) of its surface
_STATE = {}           # what the scoring processes read (inherited by fork)


def check_generation(gen):
    """The problems of one CLI JSON (include/text2hoi/export.hpp), [] when well formed."""
    missing = [k for k in ("prompt", "hand_type", "object_name", "frames", "fps", "object", "contact") if k not in gen]
    if missing:
        return [f"no {', '.join(missing)}"]
    problems, length = [], gen["frames"]
    if not isinstance(length, int) or length < 1:
        return [f"frames {length!r}"]

    def array(name, value, *shapes):
        try:
            x = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            problems.append(f"{name} is not an array of numbers")
            return None
        if not any(x.shape == s for s in shapes):
            problems.append(f"{name} has shape {x.shape}, expected {' or '.join(map(str, shapes))}")
        elif not np.isfinite(x).all():
            problems.append(f"{name} has {int((~np.isfinite(x)).sum())} NaN or infinite values")
        else:
            return x
        return None

    array("object.params", gen["object"].get("params"), (length, 10), (length, 9))
    sides = [s for s in ("left", "right") if s in gen]
    if gen["hand_type"] != ("both" if len(sides) == 2 else sides[0] if sides else None):
        problems.append(f"hand_type {gen['hand_type']!r} with hands {sides}")
    for side in sides:
        for key, shape in (("params", (length, 99)), ("joints", (length, 21, 3))):
            array(f"{side}.{key}", gen[side].get(key), shape)
    if "points" in gen["contact"]:
        array("contact.points", gen["contact"]["points"], (len(gen["contact"]["points"]), 3))
    else:
        problems.append("no contact.points")
    if "placement" in gen["object"]:
        p = gen["object"]["placement"]
        scale = array("placement.scale", p.get("scale"), ())
        rot = array("placement.rotation", p.get("rotation"), (9,))
        array("placement.translation", p.get("translation"), (3,))
        if scale is not None and scale <= 0:
            problems.append(f"placement.scale {float(scale)}")
        if rot is not None and (np.abs(rot.reshape(3, 3) @ rot.reshape(3, 3).T - np.eye(3)).max() > 1e-4
                                or np.linalg.det(rot.reshape(3, 3)) < 0):
            problems.append("placement.rotation is not a rotation")
    return problems


def placed_mesh(path, gen):
    """(vertices, faces, top) of the mesh file as the JSON's object.placement put it
    (placed = scale * R @ file vertex + translation; identity when absent)."""
    vertices, faces, top = foreign_meshes.read_mesh(path)
    p = gen["object"].get("placement", {"scale": 1.0, "rotation": np.eye(3).ravel(), "translation": np.zeros(3)})
    rot = np.asarray(p["rotation"], dtype=np.float64).reshape(3, 3)
    return p["scale"] * vertices.astype(np.float64) @ rot.T + np.asarray(p["translation"]), faces, top


def catalogue_shapes(weights):
    """{catalogue name: (plausibility.Shape, category, (vertices, faces))}: synth.objects'
    exact model where the training manifest names the catalogue object's source, else the mesh."""
    manifest = (json.loads(weights.value("text2hoi.training.manifest")).get("catalogue", {})
                if "text2hoi.training.manifest" in weights.metadata else {})
    out = {}
    for name in weights.value("text2hoi.objects.names"):
        vertices, faces, top = catalogue_mesh(weights, name)
        if name in manifest:
            category = manifest[name].split(" size ")[0]
            out[name] = (rules.synth_shape(_catalogue_object({name: vertices}, name, category)), category,
                         (vertices, faces))
        else:
            out[name] = (rules.mesh_shape(vertices, faces, top), name, (vertices, faces))
    return out


def _score_run(key):
    """(key, scored row or None, problems) of one CLI run (_STATE["runs"][key])."""
    run, mesh_path = _STATE["runs"][key]
    try:
        gen = motion.read_generation(run.json)
    except (OSError, ValueError) as e:
        return key, None, [f"unreadable: {e}"]
    problems = check_generation(gen)
    if problems:
        return key, None, problems
    if mesh_path is None:
        shape, _, (vertices, faces) = _STATE["catalogue"][gen["object_name"]]
    else:
        vertices, faces, top = placed_mesh(mesh_path, gen)
        shape = rules.mesh_shape(vertices, faces, top)
    points = np.asarray(gen["contact"]["points"], dtype=np.float64)
    extent = float(np.linalg.norm(shape.vertices.max(0) - shape.vertices.min(0)))
    off = float(np.abs(rules.MeshDistance(vertices, faces)(points)).max())  # the triangles', not the solid's
    if off > POINTS_ON_MESH * extent + 1e-5:
        problems.append(f"its object points are up to {off * 100:.2f} cm off the mesh as placed: the placement "
                        "was misread")
    try:
        seq = motion.from_generation(gen, _STATE["hands"], _STATE["rotation"], ("", "", 0))
    except AssertionError as e:
        return key, None, problems + [str(e)]
    row = rules.score(seq, shape, _STATE["hands"])
    row.update(hand_type=gen["hand_type"], object_name=gen["object_name"],
               size_m=float((shape.vertices.max(0) - shape.vertices.min(0)).max()), vertices=shape.vertices)
    return key, row, problems


def _score_truth(i):
    heldout = _STATE["heldout"]
    seq = motion.from_dataset(heldout, i, _STATE["hands"])
    return i, rules.score(seq, rules.synth_shape(_item_object(heldout, i)), _STATE["hands"])


def _pool_map(fn, items, processes):
    if processes < 2 or len(items) < 2:
        return [fn(x) for x in items]
    with multiprocessing.get_context("fork").Pool(processes) as pool:
        return pool.map(fn, items, chunksize=max(1, len(items) // (8 * processes)))


def _slim(row):
    """A scored row's per-sequence numbers (no per-frame arrays) for the JSON report."""
    keep = ("length", "tilt_deg", "turn_deg", "lift_m", "lid_rad", "reversals", "away_m", "drop_m", "held_share",
            "changes_hands", "lowest_first_m", "lowest_last_m", "signature", "hand_type", "object_name")
    f = row["frames"]
    return dict({k: row[k] for k in keep if k in row}, floating_share=float(f["floating"].mean()),
                below_frames=int(f["below_support"].sum()), penetration_max_mm=float(f["penetration"].max() * 1e3))


def _multimodality(rows_by_prompt, truth_pairs):
    """Per-prompt mean path distances of the seeds' pairs, of the ground truth's pair, and their ratio."""
    gen, gt = [], []
    for k, rows in rows_by_prompt.items():
        if len(rows) < 2 or k not in truth_pairs:
            continue
        pairs = [rules.path_distances(a, b) for n, a in enumerate(rows) for b in rows[n + 1:]]
        gen.append(np.nanmean(pairs, 0))
        gt.append(rules.path_distances(*truth_pairs[k]))
    if not gen:
        return None
    g, t = np.nanmean(gen, 0), np.nanmean(gt, 0)
    return {"prompts": len(gen), "generated_m": g.tolist(), "ground_truth_m": t.tolist(), "ratio": (g / t).tolist()}


def _foreign_summary(mesh, prompt, rows):
    """The foreign-mesh table's numbers of one mesh's runs (raw or twin; None if one is malformed)."""
    if any(r is None for r in rows):
        return None
    s = rules.summarize(rows, [prompt.verb] * len(rows))
    error = [np.linalg.norm(r["vertices"] - mesh.twin, axis=1).max() for r in rows]
    return {"placement_error_m": float(np.mean(error)),
            "size_m": float(np.mean([r["size_m"] for r in rows])),
            "lowest_first_m": float(np.mean([r["lowest_first_m"] for r in rows])),
            "hand_type": f"{sum(r['hand_type'] == prompt.hand_type for r in rows)}/{len(rows)}",
            "signature": f"{s['signature'][prompt.verb]['passed']}/{len(rows)}",
            **{k: s[k] for k in ("floating_share", "below_frames", "grip_off_support_share", "penetration_mean_mm",
                                 "penetration_max_mm")}}


def _f(x, fmt="%.1f", scale=1):
    """x * scale as fmt, n/a for a missing or nan x."""
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else fmt % (scale * x)


def _generated_rows(report):
    g, t = report["generated"], report["ground_truth"]
    lines = [f"{'':46}{'generated':>16}{'ground truth':>16}"]

    def row(name, a, b=""):
        lines.append(f"{name:46}{a:>16}{b:>16}")

    rows = (("floating (% of frames)", "floating_share", None, 100, "%.1f"),
            ("gripped on off-support frames (%)", "grip_off_support_share", None, 100, "%.1f"),
            ("off support (% of frames)", "off_support_share", None, 100, "%.1f"),
            ("penetration mean / per-sequence max (mm)", "penetration_mean_mm", "penetration_max_mm", 1, "%.2f"),
            ("largest tilt: mean / max over sequences (deg)", "tilt_max_deg", "tilt_largest_deg", 1, "%.0f"),
            ("largest turn: mean / max over sequences (deg)", "turn_max_deg", "turn_largest_deg", 1, "%.0f"))
    for n, (name, key, key2, scale, fmt) in enumerate(rows):
        row(name, *(" / ".join(_f(x[k], fmt, scale) for k in (key, key2) if k) for x in (g, t)))
        if n == 0:
            row("below support (frames > 5 mm deep, %)",
                *(f"{x['below_frames']} ({_f(x['below_share'], scale=100)})" for x in (g, t)))
    lines.append("verb signature (% passed: runs | sequences)")
    for verb in interactions.VERBS:
        row(f"  {verb}", *(f"{_f(x['share'], '%.0f', 100)} ({x['passed']}/{x['of']})" if x else "n/a"
                           for x in (g["signature"].get(verb), t["signature"].get(verb))))
    acc = report["accuracy"]
    row("hand type as the prompt says", f"{acc['hand_type']}/{acc['runs']}")
    row("object as the prompt says", f"{acc['object']}/{acc['runs']}")
    mm = report["multimodality"]
    if mm:
        row(f"multimodality, object path / wrists (cm; {mm['prompts']} prompts)",
            *(f"{_f(x[0], scale=100)} / {_f(x[1], scale=100)}" for x in (mm["generated_m"], mm["ground_truth_m"])))
        row("  ratio generated / ground truth", f"{_f(mm['ratio'][0], '%.2f')} / {_f(mm['ratio'][1], '%.2f')}")
    else:
        row("multimodality", "n/a (one seed)")
    return lines


def _foreign_rows(report):
    lines = [f"foreign meshes ({report['seeds']} seeds each; raw: the file as given, with the --up or --units a user states when the file is not +y up or is in inches; twin: placed by hand"
             f"{', --up z' if report['twin_options'] else ''})",
             f"{'mesh':16}{'run':>5}{'error cm':>10}{'size cm':>9}{'start mm':>10}{'float %':>9}{'below':>7}"
             f"{'grip %':>8}{'pen mm':>12}{'verb':>6}"]
    for name, runs in report["foreign"].items():
        for kind in ("raw", "twin"):
            r = runs[kind]
            if r is None:
                lines.append(f"{name:16}{kind:>5}  (malformed output)")
                continue
            pen = f"{_f(r['penetration_mean_mm'])}/{_f(r['penetration_max_mm'], '%.0f')}"
            lines.append(f"{name:16}{kind:>5}{_f(r['placement_error_m'], '%.2f', 100):>10}"
                         f"{_f(r['size_m'], scale=100):>9}{_f(r['lowest_first_m'], scale=1e3):>10}"
                         f"{_f(r['floating_share'], scale=100):>9}{r['below_frames']:>7}"
                         f"{_f(r['grip_off_support_share'], scale=100):>8}{pen:>12}{r['signature']:>6}")
    lines.append("  error: the largest distance of a vertex of the mesh as used from the twin's; start: the lowest "
                 "point in frame 0; verb: signature passed (runs)")
    return lines


def format_table(report):
    t = report["ground_truth"]
    lines = [f"plausibility of {report['model']}: {report['steps']}; {report['prompts']} prompts x {report['seeds']} "
             f"seeds (CLI {report['cli']}); ground truth: {t['sequences']} held-out sequences of {report['data']}", ""]
    if report["generated"]:
        lines += _generated_rows(report) + [""]
    if report["foreign"]:
        lines += _foreign_rows(report) + [""]
    return "\n".join(lines + ["rules, thresholds and their calibration: weights_tools/evaluate/plausibility.py"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="the weight file")
    ap.add_argument("--cli", required=True, help="the text2hoi binary (CMake target text2hoi_cli)")
    ap.add_argument("--data", required=True, help="heldout.npz (synth/generate_dataset.py) is here")
    ap.add_argument("--seeds", type=int, default=None, help="seeds 0 .. N-1 of each prompt (default 2; ci 1)")
    ap.add_argument("--steps", type=int, default=None, help="pass --steps K to the CLI (ci default 20)")
    ap.add_argument("--sampler", default=None, help="pass --sampler S to the CLI (ci default ddim)")
    ap.add_argument("--precision", default=None, help="pass --precision P to the CLI (fp32 or bf16)")
    ap.add_argument("--subset", choices=("all", "ci", "foreign"), default="all")
    ap.add_argument("--gt-per-verb", type=int, default=None,
                    help="ground-truth sequences a verb, the first of the split (default all; ci, foreign 3)")
    ap.add_argument("--processes", type=int, default=2, help="CLI runs and scoring processes at once (default 2)")
    ap.add_argument("--work", default=None, help="keep the meshes and the CLI's JSON files here")
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    args = ap.parse_args(argv)
    ci = args.subset == "ci"
    seeds = args.seeds or (1 if ci else 2)
    steps, sampler = args.steps or (20 if ci else None), args.sampler or ("ddim" if ci else None)
    per_verb = args.gt_per_verb if args.gt_per_verb is not None else (0 if args.subset == "all" else 3)
    prompts = {"all": list(plausibility_prompts.PROMPTS), "foreign": [],
               "ci": [plausibility_prompts.PROMPTS[i] for i in plausibility_prompts.CI_PROMPTS]}[args.subset]
    foreign = [plausibility_prompts.FOREIGN[i] for i in plausibility_prompts.CI_FOREIGN] if ci \
        else list(plausibility_prompts.FOREIGN)
    start, timing = time.time(), {}

    weights = t2h_gguf.read(args.weights)
    heldout = dataset.load(os.path.join(args.data, "heldout.npz"))
    _STATE.update(hands=handlib.load_hands(args.weights), rotation=weights.value("text2hoi.dataset.object_rotation"),
                  catalogue=catalogue_shapes(weights), heldout=heldout)
    meshes = {m.name: m for m in foreign_meshes.build()}
    cli_help = subprocess.run([args.cli, "--help"], capture_output=True, text=True).stdout
    twin_options = ("--up", "z") if "--up" in cli_help else ()

    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or tmp
        os.makedirs(work, exist_ok=True)
        runs = {}
        for j, p in enumerate(prompts):
            for s in range(seeds):
                path = os.path.join(work, f"prompt{j:02d}_seed{s}.json")
                runs["prompt", j, s] = (generate.Run(p.text, None, s, path), None)
        for j, f in enumerate(foreign):
            raw, twin = foreign_meshes.write(meshes[f.mesh], work)
            for s in range(seeds):
                path = os.path.join(work, f"{f.mesh}_%s_seed{s}.json")
                runs["raw", j, s] = (generate.Run(f.text, raw, s, path % "raw", meshes[f.mesh].stated if twin_options else ()), raw)
                runs["twin", j, s] = (generate.Run(f.text, twin, s, path % "twin", twin_options), twin)
        options = (["--steps", str(steps)] if steps else []) + (["--sampler", sampler] if sampler else [])
        options += ["--precision", args.precision] if args.precision else []
        options += ["--threads", "1"] if args.processes > 1 else []
        t = time.time()
        seconds = generate.run_all(args.cli, args.weights, [r for r, _ in runs.values()], args.processes, options)
        timing["generation"], timing["per run"] = time.time() - t, float(np.mean(seconds))
        t = time.time()
        _STATE["runs"] = runs
        scored = {key: (row, problems) for key, row, problems in _pool_map(_score_run, list(runs), args.processes)}
        timing["scoring"] = time.time() - t

    t = time.time()
    verbs = heldout.a["verb"].astype(str)
    items = [int(i) for v in interactions.VERBS for i in np.flatnonzero(verbs == v)[:per_verb or None]]
    categories = {name: category for name, (_, category, _) in _STATE["catalogue"].items()}
    kinds = {j: (p.verb, p.hand_type, categories.get(p.object)) for j, p in enumerate(prompts)}
    kind_of = list(zip(verbs, heldout.a["hand_type"].astype(str), heldout.a["category"].astype(str)))
    pair_items = {j: [i for i, k in enumerate(kind_of) if k == kind][:2] for j, kind in kinds.items()}
    extra = sorted({i for pair in pair_items.values() if len(pair) == 2 for i in pair} - set(items))
    truth = dict(_pool_map(_score_truth, items + extra, args.processes))
    timing["ground truth"] = time.time() - t

    checks = []
    for key, (row, problems) in sorted(scored.items()):
        checks.append((f"{os.path.basename(runs[key][0].json)}: well formed", not problems, "; ".join(problems)))
    gt_summary = rules.summarize([truth[i] for i in items], [verbs[i] for i in items])
    for verb, s in gt_summary["signature"].items():
        checks.append((f"ground truth {verb}: signature on >= {GT_PASS:.0%}", s["share"] >= GT_PASS,
                       f"{s['passed']}/{s['of']}"))

    good = [(key, row) for key, (row, _) in scored.items() if key[0] == "prompt" and row is not None]
    by_prompt = {j: [row for key, row in sorted(good) if key[1] == j] for j in range(len(prompts))}
    gen_summary = rules.summarize([r for _, r in good], [prompts[key[1]].verb for key, _ in good]) if good else None
    report = {
        "model": weights.value("general.name"), "weights": os.path.abspath(args.weights), "machine": machine(),
        "command": " ".join(shlex.quote(a) for a in [sys.executable] + sys.argv), "cli": args.cli,
        "data": os.path.abspath(args.data), "subset": args.subset, "prompts": len(prompts), "seeds": seeds,
        "steps": f"{steps or weights.value('text2hoi.diffusion.steps')} steps ({sampler or 'default'} sampler)",
        "twin_options": list(twin_options), "generated": gen_summary, "ground_truth": gt_summary,
        "accuracy": {"runs": len(good), "hand_type": sum(r["hand_type"] == prompts[k[1]].hand_type for k, r in good),
                     "object": sum(r["object_name"] == prompts[k[1]].object for k, r in good)},
        "multimodality": _multimodality(by_prompt, {j: (truth[p[0]], truth[p[1]]) for j, p in pair_items.items()
                                                    if len(p) == 2}),
        "runs": {"/".join(map(str, key)): dict(_slim(row), text=runs[key][0].text) if row else None
                 for key, (row, _) in sorted(scored.items())},
        "foreign": {},
        "thresholds": {k: getattr(rules, k) for k in rules.__all__ if isinstance(getattr(rules, k), (int, float))},
        "checks": [{"check": c, "passed": bool(ok), "detail": d} for c, ok, d in checks], "timing_s": timing}
    for j, f in enumerate(foreign):
        report["foreign"][f.mesh] = {kind: _foreign_summary(meshes[f.mesh], f, [scored[kind, j, s][0]
                                                                              for s in range(seeds)])
                                     for kind in ("raw", "twin")}
    timing["total"] = time.time() - start
    print(format_table(report))
    failed = [c for c in checks if not c[1]]
    for name, _, detail in failed:
        print(f"FAILED {name}: {detail}")
    print(f"plausibility: {len(checks) - len(failed)} passed, {len(failed)} failed")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(_json_safe(report), f, indent=1)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
