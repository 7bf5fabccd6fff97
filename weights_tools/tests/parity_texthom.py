"""Reference values for the denoiser and sampler tests (tests/unit/test_denoiser.cpp,
tests/unit/test_sampler.cpp), computed by the PyTorch reference modules.

    /usr/bin/python3 weights_tools/tests/parity_texthom.py OUT.t2h.gguf
    /usr/bin/python3 weights_tools/tests/parity_texthom.py --slow OUT.t2h.gguf

Models (random weights, exported with weights_tools/stages/texthom.py):
  "texthom_small"  D 32, 2 layers, 4 heads, ffn 48, 10 object features, 12 frames,
                   1200 table rows filled with random numbers (so the C++ must read the
                   stored tables, and R // 3 is not 1666);
  "texthom"        the release's size: D 512, 8 layers, 4 heads, ffn 1024, 9 object
                   features, 150 frames, 5000 sinusoid rows (default fast run only).
Schedules (weights_tools/stages/diffusion.py): "diffusion" (T 1000), "diffusion_short" (T 50).

Cases, as tensors "case.<name>.<part>":
  denoise.*   x_t (motion layout, garbage at every invalid position), text, object,
              params i64 [frames, left, right, t], expected (reference output at the valid
              positions, 0 elsewhere). The reference masks padded keys; each case is run
              twice with different garbage to show the valid outputs do not depend on it.
  sample.*    text, object, params i64 [frames, left, right, seed], sampler f32 [steps
              (0 = all), ddim?, eta, guidance], expected: the reference's loop (Schedule.respaced(steps)
              .sample) replaying the noise of rng.hpp
              (x_T from stream 3 at its motion-layout index, step t's noise from stream 4
              at t * motion_size + index). Cases with known values (imputation.hpp) add
              weight and value (motion layout) and imputation i64 [passes, border_frames].
  schedule.*  the reference schedule tensors for T 1000 and the step coefficients
              [T, 3] = (coef_x0, coef_xt, sigma).
Also broken copies of the small model ("bad_*") for the load-error tests.

--slow writes instead the paper-size model and one full 1000-step sampling case
("sample.paper"), minutes of PyTorch time: the not-by-default "slow" ctest.
"""
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import t2h_gguf  # noqa: E402
from reference import diffusion, rng  # noqa: E402
from reference.texthom import TextHOM  # noqa: E402
from stages import diffusion as diffusion_stage  # noqa: E402
from stages import texthom as texthom_stage  # noqa: E402

SMALL = dict(hand_nfeats=99, obj_nfeats=10, latent_dim=32, ff_size=48, num_layers=2, num_heads=4,
             clip_dim=16, obj_feat_dim=24, max_len=1200)
SMALL_FRAMES = 12
PAPER = dict(hand_nfeats=99, obj_nfeats=9, latent_dim=512, ff_size=1024, num_layers=8, num_heads=4,
             clip_dim=512, obj_feat_dim=2052, max_len=5000)
PAPER_FRAMES = 150
MAX_PASSES = 32  # imputation.hpp: Imputation::max_passes


def make_model(config, random_tables):
    """A TextHOM in eval mode with every parameter random (biases and LayerNorms too)."""
    m = TextHOM(**config).eval()
    with torch.no_grad():
        for name, p in m.named_parameters():
            if name.endswith("bias"):
                p.normal_(0, 0.1)
            elif "norm" in name:
                p.normal_(1, 0.1)
        if random_tables:
            m.sequence_pos_encoder.pe.normal_()   # embed_timestep shares this module
            m.sequence_hand_encoder.pe.normal_()
    return m


class Layout:
    """The C++ motion layout: [left frames x H | right frames x H | object frames x O]."""

    def __init__(self, model, frames):
        self.frames, self.hand, self.obj = frames, model.hand_nfeats, model.obj_nfeats
        self.size = frames * (2 * self.hand + self.obj)

    def split(self, flat):
        """Flat numpy vector -> the reference's three [1, frames, F] tensors."""
        h = self.frames * self.hand
        t = torch.from_numpy(np.ascontiguousarray(flat, dtype=np.float32))
        return (t[:h].reshape(1, self.frames, self.hand), t[h:2 * h].reshape(1, self.frames, self.hand),
                t[2 * h:].reshape(1, self.frames, self.obj))

    def masks(self, n, left, right):
        valid = torch.zeros(1, self.frames, dtype=torch.bool)
        valid[:, :n] = True
        none = torch.zeros_like(valid)
        return (valid if left else none), (valid if right else none), valid

    def valid(self, n, left, right):
        """Boolean vector over the flat layout: the positions the C++ computes."""
        parts = [np.zeros((self.frames, f), bool) for f in (self.hand, self.hand, self.obj)]
        for part, present in zip(parts, (left, right, True)):
            part[:n] = present
        return np.concatenate([p.ravel() for p in parts])

    def join(self, tensors):
        return np.concatenate([t.detach().numpy().ravel() for t in tensors])


def denoise_case(put, name, model, layout, n, left, right, t, gen):
    text = torch.randn(1, model.embed_text.in_features, generator=gen)
    obj = torch.randn(1, model.embed_obj.in_features, generator=gen)
    valid = layout.valid(n, left, right)
    x = torch.randn(layout.size, generator=gen).numpy()
    masks = layout.masks(n, left, right)
    outs = []
    for garbage_scale in (0.0, 100.0):  # the padded / absent-hand inputs: zeros, then large garbage
        xg = np.where(valid, x, garbage_scale * torch.randn(layout.size, generator=gen).numpy())
        with torch.no_grad():
            start = time.perf_counter()
            pred = model(*layout.split(xg), obj, torch.tensor([t]), text, *masks)
            seconds = time.perf_counter() - start
        outs.append((xg, np.where(valid, layout.join(pred), 0.0)))
    diff = float(np.abs(outs[0][1] - outs[1][1]).max())
    print(f"  denoise.{name}: frames {n}, hands {int(left)}{int(right)}, t {t}: reference {seconds * 1e3:.1f} ms, "
          f"valid outputs vary by {diff:.3g} when the padded inputs change")
    if diff > 1e-6:
        raise SystemExit(f"denoise.{name}: valid outputs depend on padded tokens ({diff})")
    put(f"case.denoise.{name}", x_t=outs[1][0], text=text[0], object=obj[0], expected=outs[1][1])
    put(f"case.denoise.{name}", params=np.array([n, left, right, t], np.int64))


def sample_case(put, name, model, layout, schedule, n, left, right, seed, gen, steps=0, method="ddpm", eta=0.0,
                guidance=1.0, known=None):
    """known: None or (weight, value, passes, border_frames), weight and value flat in the
    motion layout: the case then also has "weight", "value" and imputation i64 [passes, border]."""
    text = torch.randn(1, model.embed_text.in_features, generator=gen)
    obj = torch.randn(1, model.embed_obj.in_features, generator=gen)
    size = layout.size
    x_T = layout.split(rng.normal(seed, rng.INITIAL_MOTION, 0, size))

    def noise(t):
        return layout.split(rng.normal(seed, rng.STEP_NOISE, t * size, size))

    imputation = None
    if known is not None:
        weight, value, passes, border = known

        def known_noise(t, u, kind):  # imputation.hpp's index: ((t P + u) 3 + kind) N + offset
            return layout.split(rng.normal(seed, rng.IMPUTATION, ((t * MAX_PASSES + u) * 3 + kind) * size, size))

        imputation = diffusion.Known(layout.split(weight), layout.split(value), known_noise, n, passes, border)
    denoise = diffusion.texthom_denoiser(model, obj, text, *layout.masks(n, left, right), guidance=guidance)
    start = time.perf_counter()
    with torch.no_grad():
        out = schedule.respaced(steps or schedule.T).sample(denoise, x_T, noise, method=method, eta=eta, known=imputation)
    seconds = time.perf_counter() - start
    print(f"  sample.{name}: T {schedule.T}, steps {steps or schedule.T} {method} eta {eta} guidance {guidance}, frames {n}, "
          f"hands {int(left)}{int(right)}{', imputed' if known else ''}: reference {seconds:.1f} s")
    expected = np.where(layout.valid(n, left, right), layout.join(out), 0.0)
    put(f"case.sample.{name}", text=text[0], object=obj[0], expected=expected)
    put(f"case.sample.{name}", params=np.array([n, left, right, seed], np.int64))
    put(f"case.sample.{name}", sampler=np.array([steps, method == "ddim", eta, guidance], np.float32))
    if known is not None:
        put(f"case.sample.{name}", weight=weight, value=value, imputation=np.array([passes, border], np.int64))


def known_values(layout, gen, object_frames=(), object_features=3, hand_frames=(), hand_features=None, soft=False):
    """(weight, value) in the motion layout: object features [0, object_features) given on
    object_frames, and for each (hand, frame) in hand_frames the hand's features
    [0, hand_features) (None: all); soft adds a weight of 0.5 on the frame after each
    object keyframe."""
    weight = np.zeros(layout.size, np.float32)
    h, o = layout.frames * layout.hand, layout.obj
    for f in object_frames:
        weight[2 * h + f * o: 2 * h + f * o + object_features] = 1
        if soft and f + 1 < layout.frames and f + 1 not in object_frames:
            weight[2 * h + (f + 1) * o: 2 * h + (f + 1) * o + object_features] = 0.5
    for hand, f in hand_frames:
        start = hand * h + f * layout.hand
        weight[start: start + (hand_features or layout.hand)] = 1
    value = np.where(weight > 0, 0.5 * torch.randn(layout.size, generator=gen).numpy(), 0).astype(np.float32)
    return weight, value


class Override:
    """A Writer proxy that replaces some u32 hyper-parameters (for broken models)."""

    def __init__(self, writer, **values):
        self.writer, self.values = writer, values

    def add_tensor(self, *args):
        self.writer.add_tensor(*args)

    def add_u32(self, key, value):
        self.writer.add_u32(key, self.values.get(key.rsplit(".", 1)[1], value))


def main(out_path, slow):
    torch.manual_seed(20240611)
    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(7)
    w = t2h_gguf.Writer(model_kind="test", name="texthom references", tool="weights_tools/tests/parity_texthom.py")

    def put(case, **parts):
        for part, value in parts.items():
            array = value.detach().numpy() if hasattr(value, "detach") else np.asarray(value)
            dtype = "i64" if array.dtype.kind in "iu" else "f32"
            w.add_tensor(f"{case}.{part}", array.astype(np.int64 if dtype == "i64" else np.float32), dtype)

    full = diffusion.Schedule(T=1000)
    if slow:
        paper = make_model(PAPER, random_tables=False)
        texthom_stage.export(w, paper.state_dict(), prefix="texthom", max_frames=PAPER_FRAMES)
        diffusion_stage.export(w, steps=1000)
        sample_case(put, "paper", paper, Layout(paper, PAPER_FRAMES), full, 120, True, True, 2024, gen)
        w.write(out_path)
        return

    small = make_model(SMALL, random_tables=True)
    texthom_stage.export(w, small.state_dict(), prefix="texthom_small", max_frames=SMALL_FRAMES)
    diffusion_stage.export(w, steps=1000)
    diffusion_stage.export(w, prefix="diffusion_short", steps=50)
    w.add_u32("text2hoi.diffusion_linear.steps", 1000)
    w.add_string("text2hoi.diffusion_linear.schedule", "linear")
    w.add("text2hoi.diffusion_linear.cosine_s", 0.008, "f64")
    w.add("text2hoi.diffusion_linear.max_beta", 0.999, "f64")

    # Broken copies for the load errors.
    sd = small.state_dict()
    texthom_stage.export(w, {k: v for k, v in sd.items() if k != "out_fc_obj.fc.bias"}, prefix="bad_missing",
                         max_frames=SMALL_FRAMES)
    texthom_stage.export(Override(w, heads=5), sd, prefix="bad_heads", max_frames=SMALL_FRAMES)
    texthom_stage.export(Override(w, pe_rows=SMALL_FRAMES), sd, prefix="bad_rows", max_frames=SMALL_FRAMES)
    texthom_stage.export(Override(w, hand_features=98), sd, prefix="bad_shape", max_frames=SMALL_FRAMES)

    lay = Layout(small, SMALL_FRAMES)
    for name, n, left, right, t in [("small_both", 7, True, True, 537), ("small_left_full", 12, True, False, 999),
                                    ("small_right", 5, False, True, 0), ("small_one_frame", 1, True, True, 42),
                                    ("small_empty", 0, True, True, 3)]:
        denoise_case(put, name, small, lay, n, left, right, t, gen)

    paper = make_model(PAPER, random_tables=False)
    texthom_stage.export(w, paper.state_dict(), prefix="texthom", max_frames=PAPER_FRAMES)
    lay_paper = Layout(paper, PAPER_FRAMES)
    for name, n, left, right, t in [("paper_both_100", 100, True, True, 999), ("paper_both_150", 150, True, True, 250),
                                    ("paper_right_100", 100, False, True, 0), ("paper_left_150", 150, True, False, 731)]:
        denoise_case(put, name, paper, lay_paper, n, left, right, t, gen)

    sample_case(put, "small_1000", small, lay, full, 9, True, True, 11, gen)
    sample_case(put, "small_short_right", small, lay, diffusion.Schedule(T=50), 12, False, True,
                12345678901234567, gen)
    # Fewer steps of the 1000-step schedule: respaced DDPM, DDIM deterministic and with noise.
    sample_case(put, "small_ddpm_25", small, lay, full, 9, True, True, 11, gen, steps=25)
    sample_case(put, "small_ddim_10", small, lay, full, 6, False, True, 5, gen, steps=10, method="ddim")
    sample_case(put, "small_ddim_eta", small, lay, full, 12, True, False, 99, gen, steps=37, method="ddim", eta=0.5)
    # Classifier-free guidance: the conditional and unconditional passes, combined.
    sample_case(put, "small_guided", small, lay, full, 10, True, True, 3, gen, steps=20, method="ddim", guidance=2.5)
    sample_case(put, "small_guided_zero", small, lay, full, 7, False, True, 4, gen, steps=12, guidance=0.0)
    # Known values (imputation.hpp): object keyframes (position; soft weights), hand frames
    # (a whole first frame, a wrist-only last frame), resampling passes, DDPM and DDIM.
    sample_case(put, "known_object_ddpm", small, lay, full, 10, True, True, 21, gen,
                known=(*known_values(lay, gen, object_frames=(0, 4, 8), soft=True), 1, 3))
    sample_case(put, "known_hands_ddim", small, lay, full, 9, True, True, 22, gen, steps=15, method="ddim", eta=0.3,
                known=(*known_values(lay, gen, hand_frames=((0, 0), (1, 0), (1, 8)), hand_features=None), 1, 4))
    sample_case(put, "known_resample", small, lay, full, 8, False, True, 23, gen, steps=12, guidance=1.5,
                known=(*known_values(lay, gen, object_frames=range(8), object_features=10, hand_frames=((1, 7),),
                                     hand_features=3), 3, 2))
    sample_case(put, "known_resample_ddim", small, lay, full, 11, True, False, 24, gen, steps=10, method="ddim",
                known=(*known_values(lay, gen, object_frames=(2, 3), hand_frames=((0, 10),), hand_features=9), 2, 0))

    coefficients = torch.stack([torch.stack([*full.posterior_coefficients(t), full.posterior_std(t)])
                                for t in range(full.T)])
    put("case.schedule", betas=full.betas, alphas=full.alphas, alpha_bars=full.alpha_bars,
        alpha_bars_prev=full.alpha_prev_bars, posterior_variance=full.posterior_variance,
        posterior_log_variance_clipped=full.posterior_log_variance_clipped, steps=coefficients)
    w.write(out_path)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--slow"]
    if len(args) != 1:
        raise SystemExit(__doc__)
    main(args[0], slow="--slow" in sys.argv[1:])
