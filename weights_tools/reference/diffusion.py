"""Reference DDPM schedule and ancestral sampler of Text2HOI (x0-prediction).

Our own implementation of the release's ``lib/networks/diffusion.py`` maths
(facts: ``RELEASE_NOTES.md``, section "Diffusion").  There is no checkpoint
for it.  All schedule tensors are float32 and are computed in the release's
order, so a run replays it to float rounding; the caller supplies every noise
tensor, so a run can also be replayed exactly against another implementation.

    abar(s) = cos^2(((s + 0.008) / 1.008) * pi / 2)
    beta_i  = min(1 - abar((i+1)/T) / abar(i/T), 0.999)   (float64, then float32)
    alpha = 1 - beta, alpha_bar = cumprod(alpha), alpha_bar_prev = [1, alpha_bar[:-1]]
    var_i   = beta_i (1 - alpha_bar_prev_i) / (1 - alpha_bar_i)     (var_0 = 0)
    logvar  = log([var_1, var_1, var_2, ..., var_{T-1}])           (clipped)
    step t:  x0 = f(x_t, t);  mu = x0 * beta sqrt(abar_prev)/(1-abar)
                                 + x_t * (1-abar_prev) sqrt(alpha)/(1-abar)
             x_{t-1} = mu + exp(logvar_t / 2) * eps,  eps = 0 at t = 0
No clipping or clamping of x0 anywhere; no guidance.
"""

import math

import torch

__all__ = ["cosine_betas", "Schedule", "Known", "impose_known", "texthom_denoiser", "ReleaseNoise"]


def cosine_betas(T: int = 1000, s: float = 0.008, max_beta: float = 0.999) -> torch.Tensor:
    """Improved-DDPM cosine betas, float64 maths in Python, returned as float32."""

    def abar(u):
        return math.cos((u + s) / (1 + s) * math.pi / 2) ** 2

    betas = [min(1 - abar((i + 1) / T) / abar(i / T), max_beta) for i in range(T)]
    return torch.tensor(betas, dtype=torch.float32)


class Schedule:
    """Schedule tensors plus q_sample, posterior and the p_sample loop.

    ``schedule="cosine"`` is what the release uses (``configs/diffusion``);
    "linear" (linspace(beta_1, beta_T, T)) is the release's other option.
    """

    def __init__(self, T: int = 1000, schedule: str = "cosine", beta_1: float = 1e-4,
                 beta_T: float = 0.02, device=None):
        if schedule == "cosine":
            betas = cosine_betas(T)
        elif schedule == "linear":
            betas = torch.linspace(beta_1, beta_T, T)
        else:
            raise ValueError("unknown schedule %r" % schedule)
        self._finish(betas, torch.cumprod(1 - betas, dim=0))
        self.timesteps = list(range(T))
        if device is not None:
            self.to(device)

    def _finish(self, betas, alpha_bars):
        self.T = len(betas)
        self.betas = betas
        self.alphas = 1 - betas
        self.alpha_bars = alpha_bars
        self.alpha_prev_bars = torch.cat([torch.ones(1), self.alpha_bars[:-1]])
        self.posterior_variance = betas * (1.0 - self.alpha_prev_bars) / (1.0 - self.alpha_bars)
        self.posterior_log_variance_clipped = torch.log(
            torch.cat([self.posterior_variance[1:2], self.posterior_variance[1:]])
        )

    def respaced(self, count: int) -> "Schedule":
        """The process on ``count`` evenly spaced steps t_k = round(k (T-1)/(count-1))
        (improved-diffusion's space_timesteps): alpha_bar'_k = alpha_bar_{t_k}, beta'_k =
        1 - alpha_bar'_k / alpha_bar'_{k-1} (in float64, rounded to float32, as
        include/text2hoi/sampler.hpp). ``timesteps[k]`` is what the denoiser sees."""
        if count == self.T:
            return self
        if not 2 <= count <= self.T:
            raise ValueError(f"{count} steps requested; 2 to {self.T} allowed")
        stride = (self.T - 1) / (count - 1)
        kept = [int(math.floor(k * stride + 0.5)) for k in range(count)]  # llround: halves away from zero
        bars = self.alpha_bars[kept]
        prev = torch.cat([torch.ones(1, dtype=torch.float64), bars[:-1].double()])
        out = Schedule.__new__(Schedule)
        out._finish((1.0 - bars.double() / prev).float(), bars)
        out.timesteps = kept
        return out

    def to(self, device):
        for name in ("betas", "alphas", "alpha_bars", "alpha_prev_bars",
                     "posterior_variance", "posterior_log_variance_clipped"):
            setattr(self, name, getattr(self, name).to(device))
        return self

    # -- forward process -------------------------------------------------------
    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) eps; x0 [B, L, F], t [B] long."""
        ab = self.alpha_bars[t].reshape(-1, *([1] * (x0.dim() - 1)))
        return torch.sqrt(ab) * x0 + torch.sqrt(1 - ab) * eps

    # -- reverse process -------------------------------------------------------
    def posterior_coefficients(self, t: int):
        """(coef_x0, coef_xt) of the posterior mean at integer step t (0-dim tensors)."""
        beta, alpha = self.betas[t], self.alphas[t]
        ab, ab_prev = self.alpha_bars[t], self.alpha_prev_bars[t]
        coef_x0 = beta * torch.sqrt(ab_prev) / (1 - ab)
        coef_xt = (1 - ab_prev) * torch.sqrt(alpha) / (1 - ab)
        return coef_x0, coef_xt

    def posterior_mean(self, x0_hat: torch.Tensor, x_t: torch.Tensor, t: int) -> torch.Tensor:
        coef_x0, coef_xt = self.posterior_coefficients(t)
        return x0_hat * coef_x0 + x_t * coef_xt

    def posterior_std(self, t: int) -> torch.Tensor:
        """exp(0.5 * clipped log variance) at step t."""
        return torch.exp(0.5 * self.posterior_log_variance_clipped[t])

    def p_sample(self, x0_hat, x_t, t: int, noise=None):
        """One ancestral step x_t -> x_{t-1}; the noise is ignored (zero) at t = 0."""
        mu = self.posterior_mean(x0_hat, x_t, t)
        if t == 0 or noise is None:
            noise = torch.zeros_like(x_t)
        return mu + self.posterior_std(t) * noise

    def ddim_coefficients(self, k: int, eta: float):
        """(a, b, sigma) of DDIM's update x_prev = a x0_hat + b x_t + sigma eps at step k
        (float32, in the order of include/text2hoi/sampler.hpp)."""
        bar, prev = self.alpha_bars[k], self.alpha_prev_bars[k]
        eta = torch.tensor(eta, dtype=torch.float32)
        sigma = eta * torch.sqrt((1 - prev) / (1 - bar)) * torch.sqrt(1 - bar / prev)
        direction = torch.sqrt(torch.clamp(1 - prev - sigma * sigma, min=0)) / torch.sqrt(1 - bar)
        return torch.sqrt(prev) - direction * torch.sqrt(bar), direction, sigma

    def sample(self, denoise, x_T, noise_fn, t_start=None, method="ddpm", eta=0.0, known=None):
        """The release's DDPM loop over a tuple of streams (left, right, object); on a
        respaced schedule the same loop over its steps (the denoiser and noise_fn get
        the original timestep), or with method "ddim" DDIM's update with this eta.

        Args:
            denoise: callable (streams tuple, t int) -> tuple of x0 predictions.
            x_T: tuple of starting tensors (the release draws N(0, I)).
            noise_fn: callable t -> tuple of noise tensors for step t (t >= 1);
                it is called before ``denoise`` at each step, as the release
                draws its noise.  Not called at t = 0.
            t_start: first step (default T - 1).
            known: None, or a ``Known`` (not the release's): values imputed as
                include/text2hoi/imputation.hpp describes.
        Returns:
            tuple of x_0 samples.
        """
        xs = tuple(x_T)
        start = self.T - 1 if t_start is None else t_start
        passes = known.passes if known is not None else 1
        for k in range(start, -1, -1):
            t = self.timesteps[k]
            bar, prev = self.alpha_bars[k], self.alpha_prev_bars[k]
            for u in range(passes):
                if known is not None:
                    eta_known = known.noise(t, u, 0)
                    xs = tuple(w * (torch.sqrt(bar) * v + torch.sqrt(1 - bar) * e) + (1 - w) * x if w.any() else x
                               for x, w, v, e in zip(xs, known.weight, known.value, eta_known))
                if method == "ddpm":
                    if k > 0:
                        noises = noise_fn(t) if u == 0 else known.noise(t, u, 1)
                    else:
                        noises = (None,) * len(xs)
                    preds = denoise(xs, t)
                    xs = tuple(self.p_sample(p, x, k, n) for p, x, n in zip(preds, xs, noises))
                else:
                    a, b, sigma = self.ddim_coefficients(k, eta)
                    noises = (noise_fn(t) if u == 0 else known.noise(t, u, 1)) if float(sigma) > 0 else None
                    preds = denoise(xs, t)
                    xs = tuple(p * a + x * b + (sigma * noises[i] if noises is not None else 0)
                               for i, (p, x) in enumerate(zip(preds, xs)))
                if u + 1 < passes:
                    keep = bar / prev
                    xs = tuple(torch.sqrt(keep) * x + torch.sqrt(1 - keep) * e
                               for x, e in zip(xs, known.noise(t, u, 2)))
        if known is not None:
            xs = tuple(impose_known(x, w, v, known.border_frames, known.frames) for x, w, v in zip(xs, known.weight, known.value))
        return xs


class Known:
    """Known values for ``Schedule.sample`` (include/text2hoi/imputation.hpp).

    weight, value: tuples of tensors shaped as the streams ([B, L, F]); weight in [0, 1].
    noise: callable (t, pass, kind) -> tuple of noise tensors like the streams (kind 0:
    the known entries' forward noise, 1: a resampling pass's step noise, 2: its renoising).
    frames: the motion's valid frames (the border blend stays inside them)."""

    def __init__(self, weight, value, noise, frames, passes=1, border_frames=8):
        self.weight, self.value, self.noise = tuple(weight), tuple(value), noise
        self.frames, self.passes, self.border_frames = frames, passes, border_frames


def impose_known(x, weight, value, border_frames, frames):
    """x <- value where weight = 1 (blended where 0 < weight < 1), and the free entries
    (weight = 0) within border_frames of a fully known frame of their channel shifted by
    its residual, faded linearly (imputation.hpp, steps 4 and 5). x, weight, value:
    [B, L, F]; only frames < ``frames`` are touched."""
    x = x.clone()
    L, B = frames, border_frames
    xs, ws, vs = x[:, :L], weight[:, :L], value[:, :L]
    hard = ws == 1
    residual = torch.where(hard, vs - xs, torch.zeros_like(xs))
    blended = torch.where(ws > 0, ws * vs + (1 - ws) * xs, xs)
    if B > 0:
        # For each entry: the distance to the nearest hard frame before and after (within B).
        frame = torch.arange(L).view(1, L, 1).expand_as(xs)
        big = L + B + 1
        before = torch.full_like(xs, big, dtype=torch.long)
        after = torch.full_like(xs, big, dtype=torch.long)
        r_before, r_after = torch.zeros_like(xs), torch.zeros_like(xs)
        for d in range(B, -1, -1):  # nearer hard frames overwrite farther ones
            if d >= L:
                continue
            src = hard[:, :L - d] if d else hard
            here = torch.zeros_like(hard)
            here[:, d:] = src  # a hard frame at f - d
            r_src = torch.zeros_like(xs)
            r_src[:, d:] = residual[:, :L - d]
            before = torch.where(here, torch.full_like(before, d), before)
            r_before = torch.where(here, r_src, r_before)
            there = torch.zeros_like(hard)
            there[:, :L - d] = hard[:, d:]  # a hard frame at f + d
            r_dst = torch.zeros_like(xs)
            r_dst[:, :L - d] = residual[:, d:]
            after = torch.where(there, torch.full_like(after, d), after)
            r_after = torch.where(there, r_dst, r_after)
        w_b = torch.where(before <= B, 1 - before.float() / (B + 1), torch.zeros_like(xs))
        w_a = torch.where(after <= B, 1 - after.float() / (B + 1), torch.zeros_like(xs))
        total = w_b + w_a
        shift = (w_b * r_before + w_a * r_after) / torch.clamp(total, min=1)
        blended = torch.where((ws == 0) & (total > 0), blended + shift, blended)
    x[:, :L] = blended
    return x


def texthom_denoiser(model, obj_feat, enc_text, valid_mask_lhand=None, valid_mask_rhand=None,
                     valid_mask_obj=None, guidance=1.0):
    """Wrap a TextHOM for ``Schedule.sample``: t is broadcast to a [B] long tensor.
    guidance: classifier-free guidance scale s, x0 = x0(0) + s (x0(c) - x0(0)) where x0(0)
    has the dropped condition (force_mask: zero text and object features); 1 = none."""

    def denoise(xs, t):
        x_lhand, x_rhand, x_obj = xs
        ts = torch.full((x_obj.shape[0],), int(t), dtype=torch.long, device=x_obj.device)
        args = (x_lhand, x_rhand, x_obj, obj_feat, ts, enc_text, valid_mask_lhand, valid_mask_rhand, valid_mask_obj)
        cond = model(*args)
        if guidance == 1.0:
            return cond
        uncond = model(*args, force_mask=True)
        return tuple(u + guidance * (c - u) for c, u in zip(cond, uncond))

    return denoise


class ReleaseNoise:
    """Draws noise in the release's order from a torch.Generator (CPU replay).

    The release draws x_T as randn([n, L, 99]) for left, right, then
    randn([n, L, obj]) (on the CPU generator, then moves them to the device),
    and at every step t >= 1, before calling the model, randn_like(x_t) for
    left, right, object (on the device's generator).  ``randn_like`` keeps the
    memory layout of x_t: x_T is contiguous, but from the second step on x_t
    inherits the time-major layout of the model output (a ``[L, B, F]`` buffer
    seen as ``[B, L, F]``), and PyTorch fills such a non-contiguous tensor with a
    different (per-element) algorithm than a contiguous one.  This class
    reproduces both cases by filling a tensor of the same layout with
    ``normal_``; it matches the release's stream on CPU with one generator.
    CUDA's Philox stream cannot be reproduced here.
    """

    def __init__(self, generator: torch.Generator, n: int, n_frames: int = 150,
                 hand_nfeats: int = 99, obj_nfeats: int = 9, first_step: int = 999):
        self.g = generator
        self.first_step = first_step
        self.shapes = ([n, n_frames, hand_nfeats], [n, n_frames, hand_nfeats],
                       [n, n_frames, obj_nfeats])

    def x_T(self):
        return tuple(torch.randn(s, generator=self.g) for s in self.shapes)

    def __call__(self, t):
        if t == self.first_step:
            return tuple(torch.randn(s, generator=self.g) for s in self.shapes)
        return tuple(
            torch.empty([s[1], s[0], s[2]]).transpose(0, 1).normal_(generator=self.g)
            for s in self.shapes
        )
