"""Does the motion model denoise? Its x̂0 error on held-out motion at several noise levels.

    rows = x0_errors(texthom, schedule, batch, condition, ts=NOISE_LEVELS)
    rows[0] = {"t": 0, "object_cm": ..., "hand_cm": ..., "hand_rot6d_rms": ..., "hand_jitter_mm": ...,
               "hand_rot6d_jitter": ..., "copy_hand_cm": ..., "hand_gain": ...}

For each t the batch's ground truth x0 is noised to x_t = √ᾱ_t x0 + √(1 − ᾱ_t) ε (one fixed ε
per t, seed 0) and the model predicts x̂0(x_t, t, condition). Errors are over valid frames:
translation error |x̂0 − x0| of the object and of the present hands (cm, mean over frames),
and the RMS error of the hands' rot6d entries. The jitter columns are the same for the
second frame difference of the error, e_{k+1} − 2 e_k + e_{k−1} with e = x̂0 − x0, over
runs of three valid frames: the part of the error that changes from frame to frame (an
offset or a slow drift does not count), the hands' translations as a mean norm in mm and
their rot6d entries as an RMS — an x̂0 that copies x_t's noise trembles (at t = 0 a copy
gives ~25 mm), a smooth one does not. ``copy_hand_cm`` is the error of x_t / √ᾱ_t itself,
what simply reading the input gives. ``hand_gain`` is how far x̂0's hand translations follow
x_t's: both hands' translations in x_t are shifted as a 1 cm shift of x0 would shift them
(by √ᾱ_t cm) and the gain is x̂0's shift in cm, mean over coordinates and valid frames. A
network that denoises has it near 1 at small t (at t = 0 x_t tells x0 to ~1 cm, finer than
any condition does) and falling with t; a constant small gain at every t is a network that
passes a fixed fraction of x_t through and otherwise predicts the mean placement.

A network that denoises gets more exact as t falls (at t = 0, x_t is x0 within about 1 cm: 0.64 cm per coordinate).
A row that stays flat from t = 900 down to t = 0 means the network ignores x_t and
predicts one mean motion per condition: every sample is then that mean — an object that
drifts instead of resting, hands that never leave it, multimodality near 0.
"""

import torch

from train import motion

__all__ = ["NOISE_LEVELS", "x0_errors", "condition_of", "format_rows"]

NOISE_LEVELS = (0, 10, 100, 300, 900)
AGENTS = ("x_lhand", "x_rhand", "x_obj")
GAIN_SHIFT = 0.01  # m, the shift of x0 that hand_gain follows through x_t


@torch.no_grad()
def x0_errors(texthom, schedule, batch, condition, ts=NOISE_LEVELS):
    """One row per t (module docstring); ``batch``: a train.data.MotionData batch,
    ``condition``: its object condition F (train.motion.object_condition)."""
    texthom = texthom.eval()
    valid = {"x_lhand": batch["valid_l"], "x_rhand": batch["valid_r"], "x_obj": batch["valid"]}
    rows = []
    for t in ts:
        tt = torch.full((batch["x_obj"].shape[0],), int(t), dtype=torch.long)
        gen = torch.Generator().manual_seed(0)
        xs = [schedule.q_sample(batch[k], tt, torch.randn(batch[k].shape, generator=gen)) for k in AGENTS]
        signal = schedule.alpha_bars[int(t)].sqrt()  # x_t's scale of x0

        def predict(x_lhand, x_rhand, x_obj):
            return dict(zip(AGENTS, texthom(x_lhand, x_rhand, x_obj, condition, tt, batch["c_text"],
                                            batch["valid_l"], batch["valid_r"], batch["valid"])))

        preds = predict(*xs)
        copies = {k: x / signal for k, x in zip(AGENTS, xs)}
        shift = torch.zeros(batch["x_lhand"].shape[-1])
        shift[:3] = GAIN_SHIFT * signal
        moved = predict(xs[0] + shift, xs[1] + shift, xs[2])

        def translation_cm(pred, keys):
            err = torch.cat([(pred[k][..., :3] - batch[k][..., :3]).norm(dim=-1)[valid[k]] for k in keys])
            return float(err.mean()) * 100

        hands = ("x_lhand", "x_rhand")
        rot = torch.cat([((preds[k][..., 3:] - batch[k][..., 3:]) ** 2)[valid[k]].flatten() for k in hands])
        jitter = torch.cat([_second_difference(preds[k] - batch[k], valid[k]) for k in hands])
        rows.append({"t": int(t), "object_cm": translation_cm(preds, ("x_obj",)),
                     "hand_cm": translation_cm(preds, hands), "hand_rot6d_rms": float(rot.mean().sqrt()),
                     "hand_jitter_mm": float(jitter[:, :3].norm(dim=-1).mean()) * 1000,
                     "hand_rot6d_jitter": float((jitter[:, 3:] ** 2).mean().sqrt()),
                     "copy_hand_cm": translation_cm(copies, hands),
                     "hand_gain": float(torch.cat([(moved[k][..., :3] - preds[k][..., :3])[valid[k]].flatten()
                                                   for k in hands]).mean()) / GAIN_SHIFT})
    return rows


def _second_difference(err, valid):
    """[N, F]: e_{k+1} - 2 e_k + e_{k-1} of err [B, L, F] where frames k-1, k, k+1 are valid."""
    second = err[:, 2:] - 2 * err[:, 1:-1] + err[:, :-2]
    return second[valid[:, 2:] & valid[:, 1:-1] & valid[:, :-2]]


def format_rows(rows):
    """The table's "Denoiser" lines."""
    lines = ["       t   object cm   hands cm   hands rot6d rms   jitter: hands mm   rot6d   x_t alone: hands cm"
             "   x_t gain"]
    lines += [f"  {r['t']:6d}   {r['object_cm']:9.2f}   {r['hand_cm']:8.2f}   {r['hand_rot6d_rms']:15.4f}   "
              f"{r['hand_jitter_mm']:16.2f}   {r['hand_rot6d_jitter']:5.4f}   {r['copy_hand_cm']:19.2f}"
              f"   {r['hand_gain']:8.3f}" for r in rows]
    return lines


def condition_of(pointfeat, data, batch):
    """F of a batch: the PointNet global feature of each item's object, its ground-truth
    contact map, scale and centroid (as training gives it)."""
    feats = motion.global_features(pointfeat, data.objects)
    return motion.object_condition(feats[batch["obj"]], batch["contact"], batch["scale"], batch["centroid"])
