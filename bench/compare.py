"""One table from the benchmark's JSON files (scripts/bench.sh runs it; bench/README.md).

    python3 bench/compare.py DIR [DIR ...] [--note TEXT]

Each DIR holds one model's results: pytorch.json (weights_tools/bench_reference.py),
cpp.json (t2h_bench) and, when the WebAssembly build ran, wasm.json (t2h_bench under
node); the folder's name labels the model. Per row: the medians, the time ratios
C++/PyTorch and WASM/C++ (below 1 = faster), the achieved GFLOP/s of each (the useful
FLOPs that t2h_bench counts for the row, over that implementation's median) and its
fraction of the same implementation's GEMM peak; then the GEMM peaks, the peak RSS, and
the targets of issue #6. --note adds a line (e.g. why WASM did not run). Standard
library only.
"""

import argparse
import json
import os

IMPLEMENTATIONS = ("pytorch", "cpp", "wasm")


def load(folder):
    out = {}
    for name in IMPLEMENTATIONS:
        path = os.path.join(folder, f"{name}.json")
        if os.path.exists(path):
            with open(path) as f:
                out[name] = json.load(f)
    if "cpp" not in out or "pytorch" not in out:
        raise SystemExit(f"compare: {folder} needs cpp.json and pytorch.json")
    return out


def rows_by_key(result):
    return {r["key"]: r for r in result["rows"]}


def ratio(a, b):
    return f"{a / b:.2f}" if a and b else "-"


def wasm_ratio(key, w, c, res):
    """WASM/C++ of a row; the generation per step when the two ran different step counts."""
    ws, cs = res["wasm"]["steps"], res["cpp"]["steps"]
    if key != "generation" or ws == cs or not w:
        return ratio(w and w["median_ms"], c["median_ms"])
    return ratio(w["median_ms"] / ws, c["median_ms"] / cs) + "*"


def rate(flops, row, peak):
    """'GFLOP/s (fraction of peak)' of a row, or '-'."""
    if not flops or row is None:
        return "-"
    g = flops / row["median_ms"] * 1e-6
    return f"{g:7.1f} ({100 * g / peak:3.0f} %)"


def model_table(label, res):
    torch, cpp, wasm = (rows_by_key(res[n]) if n in res else None for n in IMPLEMENTATIONS)
    m = res["cpp"]["model"]
    lines = [f"{label}: {m['name'] or m['path']} (denoiser D={m['d_model']}, {m['layers']} layers, {m['heads']} heads, "
             f"FFN {m['ffn']}; CLIP {m['clip_width']} x {m['clip_layers']}; refiner D={m['refiner_d_model']}, "
             f"{m['refiner_layers']} layers)"]
    head = f"  {'stage':<40} {'PyTorch ms':>11} {'C++ ms':>11} {'C++/PyTorch':>11}"
    if wasm:
        head += f" {'WASM ms':>11} {'WASM/C++':>8}"
    head += f"  {'GFLOP/s PyTorch':>16}  {'GFLOP/s C++':>16}" + (f"  {'GFLOP/s WASM':>16}" if wasm else "")
    lines.append(head)
    peaks = {n: res[n]["gemm_peak_gflops"] for n in res}
    for key, c in cpp.items():
        t, w = torch.get(key), wasm.get(key) if wasm else None
        flops = c["flops"]
        line = f"  {c['label']:<40} {t['median_ms'] if t else float('nan'):11.2f} {c['median_ms']:11.2f} " \
               f"{ratio(c['median_ms'], t and t['median_ms']):>11}"
        if wasm:
            line += f" {w['median_ms'] if w else float('nan'):11.2f} {wasm_ratio(key, w, c, res):>8}"
        line += f"  {rate(flops, t, peaks['pytorch']):>16}  {rate(flops, c, peaks['cpp']):>16}"
        if wasm:
            line += f"  {rate(w and w['flops'], w, peaks['wasm']):>16}"  # its own count (its own steps)
        lines.append(line)
    peak = f"  {'GEMM peak, GFLOP/s':<40} {peaks['pytorch']:11.1f} {peaks['cpp']:11.1f} {'':>11}"
    rss = f"  {'peak RSS, MiB':<40} {res['pytorch']['peak_rss_mib']:11.1f} {res['cpp']['peak_rss_mib']:11.1f} " \
          f"{ratio(res['cpp']['peak_rss_mib'], res['pytorch']['peak_rss_mib']):>11}"
    if wasm:
        peak += f" {peaks['wasm']:11.1f}"
        rss += f" {res['wasm']['peak_rss_mib']:11.1f} {ratio(res['wasm']['peak_rss_mib'], res['cpp']['peak_rss_mib']):>8}"
    if wasm and res["wasm"]["steps"] != res["cpp"]["steps"]:
        lines.append(f"  * WASM's generation ran {res['wasm']['steps']} steps, the others {res['cpp']['steps']}: "
                     f"its ratio is per step")
    lines += [peak, rss, ""] + targets(res, cpp, torch, wasm)
    return lines


def targets(res, cpp, torch, wasm):
    """The three speed targets of issue #6, each with its measured value."""
    steps = res["cpp"]["steps"]
    speedup = torch["generation"]["median_ms"] / cpp["generation"]["median_ms"]
    g = cpp["denoiser_step_150"]
    fraction = g["flops"] / g["median_ms"] * 1e-6 / res["cpp"]["gemm_peak_gflops"]
    out = [f"  target: generation ({steps} steps; the target's: 1000) >= 3x faster than PyTorch at the same threads: {speedup:.2f}x "
           f"({'met' if speedup >= 3 else 'not met'}; C++ on {res['cpp']['threads_used']} threads, "
           f"PyTorch on {res['pytorch']['threads_used']})",
           f"  target: denoiser step (150 frames) >= 60 % of the GEMM peak: {100 * fraction:.0f} % "
           f"({'met' if fraction >= 0.6 else 'not met'})"]
    if wasm:
        slowdown = (wasm["generation"]["median_ms"] / res["wasm"]["steps"]) / (cpp["generation"]["median_ms"] / steps)
        out.append(f"  target: WASM single-thread within 2.5x of native single-thread (generation, per step): "
                   f"{slowdown:.2f}x ({'met' if slowdown <= 2.5 else 'not met'})")
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folders", nargs="+")
    p.add_argument("--note", action="append", default=[])
    args = p.parse_args(argv)
    results = [(os.path.basename(os.path.normpath(d)), load(d)) for d in args.folders]
    first = results[0][1]
    threads = ", ".join(f"{n} {first[k]['threads_used']}" for k, n in (("pytorch", "PyTorch"), ("cpp", "C++"), ("wasm", "WASM"))
                        if k in first)
    print(f"machine: {first['cpp']['cpu']} ({first['cpp'].get('cpu_features', 'features not recorded')}), "
          f"{first['cpp']['logical_cpus']} logical CPUs; threads requested "
          f"{first['cpp']['threads_requested']}, used: {threads}; generation: {first['cpp']['steps']} steps, "
          f"{first['cpp']['frames']} frames, both hands; medians of {first['cpp']['repeats']} runs (generation: "
          f"{next(r['runs'] for r in first['cpp']['rows'] if r['key'] == 'generation')})")
    for note in args.note:
        print(f"note: {note}")
    for label, res in results:
        print()
        print("\n".join(model_table(label, res)))


if __name__ == "__main__":
    main()
