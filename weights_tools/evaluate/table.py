"""The quality table of the embedded default (issue #4 section 5): rows, targets, text.

    report = {"text": text_row(...), "physical": {...: physical.summarize(...)},
              "classifier": {...: classifier_row(...)}, ...}
    report["targets"] = targets(report)
    print(format_table(report))

Rows: "ground_truth" (the held-out sequences themselves), "settled" (the CLI's output:
refined, then settled by include/text2hoi/settle.hpp, which is not the release's), "refined"
(the same runs' refiner output, as --no-settle gives it: the release's pipeline) and
"coarse" (before the refiner, as --no-refine --no-settle gives them).
"""

import numpy as np

from . import classifier, denoising, handover, physical, text_metrics

__all__ = ["ROWS", "text_row", "classifier_row", "targets", "format_table"]

ROWS = (("ground_truth", "ground truth"), ("settled", "settled"), ("refined", "with refiner"),
        ("coarse", "w/o refiner"))


def text_row(data, predictions, catalogue):
    """Text-only metrics from (hand type, catalogue name, frames) per held-out sequence;
    ``catalogue``: the weight file's object names."""
    a = data.a
    hand = np.array([p[0] for p in predictions]) == a["hand_type"][:len(predictions)].astype(str)
    cats = [str(c) for c in a["category"][:len(predictions)]]
    lookup = np.array([p[1] is not None and text_metrics.category_of(p[1]) == c for p, c in zip(predictions, cats)])
    known = {text_metrics.category_of(n) for n in catalogue}
    seen = np.array([c in known for c in cats])
    true_len = a["length"][:len(predictions)].astype(np.float64)
    err = np.abs(np.array([p[2] for p in predictions]) - true_len)
    return {"prompts": len(predictions), "hand_type_accuracy": float(hand.mean()),
            "object_lookup_accuracy": float(lookup.mean()),
            "object_lookup_accuracy_catalogued": float(lookup[seen].mean()) if seen.any() else float("nan"),
            "length_error_frames": float(err.mean()), "length_error_relative": float((err / true_len).mean())}


def classifier_row(model, feats, verbs, types, reference, rng, groups=None):
    """Recognition, FID (against ``reference`` embeddings), diversity and, given
    ``groups`` (lists of feature arrays, one per prompt), multimodality."""
    emb, verb_logits, type_logits = classifier.embed(model, feats)
    return {"sequences": len(feats), "accuracy_top3": classifier.top_k_accuracy(verb_logits, verbs, 3),
            "accuracy_top1": classifier.top_k_accuracy(verb_logits, verbs, 1),
            "hand_type_accuracy": classifier.top_k_accuracy(type_logits, types, 1),
            "fid": classifier.frechet_distance(emb, reference), "diversity": classifier.diversity(emb, rng),
            "multimodality": classifier.multimodality([classifier.embed(model, g)[0] for g in groups])
            if groups else float("nan")}


def targets(report):
    """Issue #4's targets: (name, value, target, met)."""
    t, p = report["text"], report["physical"]
    rows = [("hand type accuracy", t["hand_type_accuracy"], ">= 0.97", t["hand_type_accuracy"] >= 0.97),
            ("object lookup accuracy", t["object_lookup_accuracy"], ">= 0.95", t["object_lookup_accuracy"] >= 0.95)]
    if "settled" in p:  # the CLI's output: refiner, then settling
        r, c = p["settled"]["realism"], p["coarse"]["realism"]
        rows += [("realism of the output (refined+settled)", r, ">= 0.90 and > w/o refiner", r >= 0.90 and r > c),
                 ("mean penetration of the output (mm)", p["settled"]["penetration_mean_mm"], "< 3",
                  p["settled"]["penetration_mean_mm"] < 3)]
    return [{"name": n, "value": v, "target": g, "met": bool(m)} for n, v, g, m in rows]


def _cells(row, columns):
    return "".join(f"{'-' if row.get(k) is None or np.isnan(row[k]) else fmt.format(row[k]):>{w}}"
                   for k, fmt, w in columns)


def format_table(report):
    """The plain-text table (with the definitions as its footer)."""
    out = [f"text2hoi quality table: {report['model']}", f"  weights  {report['weights']}",
           f"  machine  {report['machine']}", f"  command  {report['command']}",
           f"  data     {report['data']}: {report['heldout']} held-out sequences; {report['items']} items generated "
           f"(seeds {report['seed']} + item), steps {report['steps']}", ""]
    t = report["text"]
    out += [f"Text (all {t['prompts']} held-out prompts, reference stages of the weight file; "
            f"they agree with the CLI on {report['text_agreement']})",
            f"  hand type accuracy       {t['hand_type_accuracy']:.3f}",
            f"  object lookup accuracy   {t['object_lookup_accuracy']:.3f}   "
            f"({t['object_lookup_accuracy_catalogued']:.3f} on categories the catalogue names)",
            f"  length error             {t['length_error_frames']:.1f} frames   "
            f"({t['length_error_relative']:.3f} of the true length)", ""]
    columns = [("penetration_mean_mm", "{:.2f}", 10), ("penetration_max_mm", "{:.2f}", 10),
               ("volume_cm3", "{:.3f}", 10), ("contact_ratio", "{:.3f}", 9), ("hand_jerk", "{:.1f}", 10),
               ("object_jerk", "{:.1f}", 10), ("must_hold_share", "{:.3f}", 10), ("realism", "{:.3f}", 9)]
    out += [f"Physical ({report['items']} items, per frame)",
            f"  {'':14}{'pen mean':>10}{'pen max':>10}{'volume':>10}{'contact':>9}{'hand jerk':>10}{'obj jerk':>10}"
            f"{'must hold':>10}{'realism':>9}",
            f"  {'':14}{'mm':>10}{'mm':>10}{'cm3':>10}{'':>9}{'m/s3':>10}{'m/s3':>10}{'share':>10}{'':>9}"]
    p = report["physical"]
    out += [f"  {label:14}" + _cells(p[key], columns) for key, label in ROWS if key in p]
    lost = [(label, p[key]["lost"]) for key, label in ROWS if key in p and "lost" in p[key]]
    if lost:
        columns = [(k, "{:.3f}", 10) for k in ("deep", "inside", "touching", "near", "far", "slow")]
        out += ["", "Where realism is lost (shares of all frames; deep + the four no-grip columns = 1 - realism)",
                f"  {'':14}{'deep':>10}   {'must hold, no grip; nearest hand vertex':<37}{'slow hold':>10}",
                f"  {'':14}{'>= 5 mm':>10}{'inside':>10}{'< 5 mm':>10}{'< 1 cm':>10}{'farther':>10}"
                f"{f'< {physical.SLOW_HOLD * 100:g} cm/s':>10}"]
        out += [f"  {label:14}" + _cells(row, columns) for label, row in lost]
    if report.get("denoiser"):
        out += ["", f"Denoiser (x̂0 error on the {report['items']} items' ground truth noised to x_t; "
                "flat from t = 900 to 0 = x_t ignored)"]
        out += ["  " + line for line in denoising.format_rows(report["denoiser"])]
    c = report["classifier"]
    columns = [("accuracy_top3", "{:.3f}", 10), ("accuracy_top1", "{:.3f}", 10), ("hand_type_accuracy", "{:.3f}", 10),
               ("fid", "{:.2f}", 9), ("diversity", "{:.2f}", 10), ("multimodality", "{:.2f}", 14)]
    out += ["", f"Motion classifier ({c['file']})",
            f"  {'':14}{'acc top-3':>10}{'acc top-1':>10}{'hand type':>10}{'FID':>9}{'diversity':>10}"
            f"{'multimodality':>14}"]
    out += [f"  {label:14}" + _cells(c[key], columns) for key, label in (("ground_truth_all", "ground truth*"),) + ROWS
            if key in c]
    if report.get("passes"):
        h = report["passes"]
        out += ["", f"Directed passes ({', '.join(n for n, _ in handover.PASSED)}, both ways, {h['seeds']} seeds each; "
                f"ground truth: the first {h['ground_truth']['sequences']} held-out passes)",
                f"  {'':14}{'named way':>10}{'handed over':>12}"]
        out += [f"  {label:14}{h[key]['named_way']:>5} / {h[key]['sequences']:<2}{h[key]['handed_over']:>7} / "
                f"{h[key]['sequences']:<2}" for key, label in ROWS if key in h]
    out += ["", "Targets (issue #4)"]
    out += [f"  {'met ' if r['met'] else 'MISS'}  {r['name']:40} {r['value']:.3f}   target {r['target']}"
            for r in report["targets"]]
    out += ["", "Timing: " + ", ".join(f"{k} {v:.1f} s" for k, v in report["timing_s"].items())]
    out += [f"Note: {n}" for n in report["notes"]]
    out += ["", "Definitions:",
            "  pen mean / max: depth of the deepest hand vertex inside the object (exact SDF), mean over frames /",
            "    worst frame of each sequence averaged; volume: hand-mesh voxels "
            f"({physical.VOXEL * 1e3:g} mm) inside the object, mean per frame",
            f"  a frame must hold when an object point moves faster than {physical.HOLD_SPEED:g} m/s; contact: a hand "
            f"has >= {physical.MIN_TIPS} fingertips within 5 mm",
            "    of the surface (ratio over must-hold frames); jerk: |3rd finite difference| at 30 fps, hand joints / "
            "object points",
            "  must hold share: the share of frames that must hold (in the ground truth, the frames the object is "
            "carried)",
            f"  realism: share of frames with penetration < {physical.MAX_DEPTH * 1e3:g} mm and, on must-hold frames, "
            "contact",
            "  classifier: GRU on joints relative to the object + object pose, trained on the train split; FID against "
            "all held-out",
            "    ground truth (the ground-truth row: the evaluated items against all); diversity over "
            f"{classifier.DIVERSITY_PAIRS} random pairs",
            "    (all when fewer); multimodality: mean pairwise distance of one prompt's seeds; "
            "ground truth*: all held-out sequences",
            f"  directed passes: named way = the object moves > {handover.NAMED_WAY * 100:g} cm along x towards the "
            "second hand; handed over = frames",
            f"    only the first hand touches it (nearest vertex < {handover.TOUCH_GAP * 100:g} cm) and frames only the "
            f"second does, >= {handover.MIN_FRAMES} each, the first's earlier"]
    return "\n".join(out)
