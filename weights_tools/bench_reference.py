"""The rows of bench/bench.cpp (t2h_bench) on our PyTorch reference (issue #6).

    /usr/bin/python3 weights_tools/bench_reference.py MODEL.t2h.gguf [--threads N] [--repeats R]
        [--generation-repeats G] [--steps K] [--object NAME|MESH.obj] [--json FILE]

The reference modules of the same weight file (reference/load.py) on the CPU, with
torch.set_num_threads(N) (default: the machine's logical CPUs), in eval mode under no_grad,
computing what the release computes: CLIP over all 77 positions, the denoiser and the
refiner over the whole 150-frame layout with the padded keys masked. Rows (keys, inputs
and sizes as t2h_bench's):

    clip_encode          pipeline.encode_text (tokenizer + text tower) of the prompt
    denoiser_step_100    TextHOM.forward, 100 valid frames, both hands
    denoiser_step_150    the same, 150 valid frames (max_frames when the model has fewer)
    generation           pipeline.generate: both hands, 150 frames, K steps (default: the
                         schedule's), refiner on
    refiner              Refiner.forward, both hands, 150 frames
    hand_layer           ManoLayer.forward_network, one hand, 150 frames
    gemm_512x2048x512    torch.nn.functional.linear, x[512, 512] W[2048, 512]^T
    gemm_1024x1024x1024  the same, square

Each row is the median (and minimum) of R timed runs after one untimed warm-up; the
generation runs G times (default 1) without one. The JSON has t2h_bench's layout; FLOPs
are given for the GEMM rows only (bench/compare.py takes the model rows' useful FLOPs from
t2h_bench's JSON). Peak RSS is VmHWM of the process (torch itself included).
"""

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import torch

TOOLS = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, TOOLS)
import t2h_gguf  # noqa: E402
from convert import read_obj  # noqa: E402
from reference import load, pipeline  # noqa: E402

PROMPT = "Pass the mug from the left hand to the right hand."  # bench.cpp's
GEMMS = ((512, 2048, 512), (1024, 1024, 1024))


def object_mesh(file, name):
    """(vertices, triangles, top labels or None) of a mesh file (.obj) or a catalogue name
    (empty: the first catalogue object with a mesh)."""
    if name.endswith(".obj"):
        verts, faces, top = read_obj(name)
        return verts, faces.astype(np.int64), top
    names = list(file.value("text2hoi.objects.names")) if "text2hoi.objects.names" in file.metadata else []
    meshes = [n for n in names if f"objects.{n}.vertices" in file.tensors]
    if not name and not meshes:
        sys.exit("bench_reference: the weight file has no catalogue mesh: pass --object MESH.obj")
    name = name or meshes[0]
    if name not in meshes:
        sys.exit(f"bench_reference: no catalogue mesh '{name}' in the weight file")
    prefix = f"objects.{name}."
    top = (file.tensor(prefix + "top") != 0).astype(np.uint8) if prefix + "top" in file.tensors else None
    return file.tensor(prefix + "vertices"), file.tensor(prefix + "triangles").astype(np.int64), top


def time_runs(f, warmup, repeats):
    """Milliseconds of each of `repeats` runs of f after `warmup` untimed ones."""
    ms = []
    for i in range(warmup + repeats):
        start = time.perf_counter()
        f()
        if i >= warmup:
            ms.append((time.perf_counter() - start) * 1e3)
    return ms


def peak_rss_mib():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024


def cpu_model():
    with open("/proc/cpuinfo") as f:
        return next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "unknown")


@torch.no_grad()
def measure(m, mesh, args):
    """[(key, label, milliseconds, flops or None)] of every row."""
    gen = torch.Generator().manual_seed(3)
    texthom = m.texthom
    frames = min(150, m.max_frames)
    steps = args.steps or m.schedule.T
    rows = []

    c_text = pipeline.encode_text(m, PROMPT)
    rows.append(("clip_encode", "CLIP text encode", time_runs(lambda: pipeline.encode_text(m, PROMPT), 1, args.repeats), None))

    x = [torch.randn(1, m.max_frames, n, generator=gen) for n in (texthom.hand_nfeats,) * 2 + (texthom.obj_nfeats,)]
    obj_feat = 0.1 * torch.randn(1, texthom.embed_obj.in_features, generator=gen)
    t = torch.full((1,), m.schedule.T // 2, dtype=torch.long)
    for key, length in (("denoiser_step_100", min(100, m.max_frames)), ("denoiser_step_150", frames)):
        valid = torch.arange(m.max_frames)[None] < length
        step = lambda: texthom(x[0], x[1], x[2], obj_feat, t, c_text, valid, valid, valid)  # noqa: E731
        rows.append((key, f"denoiser step, {length} frames, both hands", time_runs(step, 1, args.repeats), None))

    verts, faces, top = mesh
    run = lambda: pipeline.generate(m, PROMPT, verts, faces, 1, hand_type="both", frames=frames, vertex_top=top,  # noqa: E731
                                    steps=0 if steps == m.schedule.T else steps)
    rows.append(("generation", f"generation, {steps} steps, {frames} frames", time_runs(run, 0, args.generation_repeats), None))

    inputs = 0.1 * torch.randn(1, m.max_frames, m.refiner.hand_input_nfeats, generator=gen)
    valid = torch.arange(m.max_frames)[None] < frames
    rows.append(("refiner", f"refiner, {frames} frames, both hands",
                 time_runs(lambda: m.refiner(inputs, inputs, valid, valid), 1, args.repeats), None))

    hand = m.mano["right"]
    pose = 0.1 * torch.randn(frames, 3 + 6 * hand.num_joints, generator=gen)
    pose[:, 3::6] += 1  # rot6d near the identity, as bench.cpp's
    pose[:, 6::6] += 1
    rows.append(("hand_layer", f"hand layer, {frames} frames", time_runs(lambda: hand.forward_network(pose), 1, args.repeats), None))

    for mm, n, k in GEMMS:
        a, w = torch.randn(mm, k, generator=gen), torch.randn(n, k, generator=gen)
        name = f"{mm}x{n}x{k}"
        rows.append((f"gemm_{name}", f"GEMM {name}, as a Linear layer",
                     time_runs(lambda: torch.nn.functional.linear(a, w), 1, args.repeats), 2.0 * mm * n * k))
    return rows, steps, frames


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("model")
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--generation-repeats", type=int, default=1)
    p.add_argument("--steps", type=int, default=0, help="diffusion steps of the generation (default: the schedule's)")
    p.add_argument("--object", default="", help="catalogue name or OBJ file (default: the first catalogue mesh)")
    p.add_argument("--json")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    f = t2h_gguf.read(args.model)
    m = load.load_models(f)
    rows, steps, frames = measure(m, object_mesh(f, args.object), args)

    median = lambda ms: statistics.median(ms)  # noqa: E731
    gemm_peak = max(flops / median(ms) * 1e-6 for _, _, ms, flops in rows if flops)
    rss = peak_rss_mib()
    print(f"bench_reference (PyTorch {torch.__version__}): {args.model}; {cpu_model()}, {os.cpu_count()} logical CPUs, "
          f"{torch.get_num_threads()} torch threads")
    print(f"\n  {'stage':<44} {'median ms':>12} {'min ms':>12} {'runs':>5}")
    for _, label, ms, _ in rows:
        print(f"  {label:<44} {median(ms):12.3f} {min(ms):12.3f} {len(ms):5d}")
    print(f"\n  GEMM peak {gemm_peak:.2f} GFLOP/s; peak RSS {rss:.1f} MiB")
    if args.json:
        result = dict(
            implementation="PyTorch", torch_version=torch.__version__,
            model=dict(path=args.model, name=f.value("general.name") if "general.name" in f.metadata else "",
                       d_model=m.texthom.latent_dim, layers=len(m.texthom.seqTransEncoder.layers),
                       heads=m.texthom.seqTransEncoder.layers[0].self_attn.num_heads, max_frames=m.max_frames),
            threads_requested=args.threads, threads_used=torch.get_num_threads(), repeats=args.repeats, steps=steps,
            frames=frames, prompt=PROMPT,
            rows=[dict(key=k, label=label, median_ms=median(ms), min_ms=min(ms), runs=len(ms), flops=flops)
                  for k, label, ms, flops in rows],
            gemm_peak_gflops=gemm_peak, peak_rss_mib=rss, cpu=cpu_model(), logical_cpus=os.cpu_count())
        with open(args.json, "w") as out:
            json.dump(result, out, indent=1)


if __name__ == "__main__":
    main()
