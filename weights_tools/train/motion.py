"""Stage 4: the motion diffusion transformer (TextHOM), as architecture.md section 12:
x0 prediction, t uniform, condition dropout 0.1, losses on valid frames only:

    L = L_diff + w_vel L_vel + w_acc L_acc + w_path L_path + w_dm L_dm + L_ro
    L_diff  MSE(x0_hat, x0) over present hands and the object, translations weighted
            by w_t (metres are small next to rot6d entries, and matter more to the eye)
    L_vel   the same on frame-to-frame differences: E[x0 | x_t] minimises it too, but it
            weighs frame-to-frame error (x̂0 copying x_t's noise: trembling hands) more
    L_acc   the same on second differences: an x̂0 that passes x_t's high frequencies has
            its samples tremble (the sampler's chain keeps them, models/QUALITY.md)
    L_path  MSE of the object's way from its first frame (translation minus the first
            frame's): in L_diff a carried object's few centimetres weigh little next to
            99 hand features, and whole runs came out with objects that moved on 8 % of
            the frames (36 % in the data) or sat still when the prompt lifts them
    L_dm    MSE of joint-to-object-point distances (21 joints x a random subset of the
            1024 posed points), where the ground-truth distance is below 2 cm
    L_ro    MSE of the hand-object relative rotation R_obj^T R_hand (global orientation)

Two phases: the network learns to denoise without L_acc (w_acc = 0, lr LR on a cosine
schedule; with L_acc from the start it first learnt a mean motion and was far behind after
1800 steps), then a short calming phase (stage "texthom_calm") fine-tunes it with w_acc at
a constant CALM_LR. With ``bfloat16`` both run the encoder layers' matmuls in bfloat16
(bfloat16_matmuls; train_default.py --bfloat16).

The object condition F = [PointNet global feature | ground-truth contact map | scale |
centroid] (the sampled contact map replaces the ground truth at inference), the text
feature c_text from the frozen text encoder.
"""

import contextlib

import torch

from reference.diffusion import Schedule
from reference.refiner import rot6d_to_rotmat, transform_object_points
from reference.texthom import TextHOM

from . import loop

__all__ = ["object_condition", "global_features", "build", "zero_residual_branches", "train", "noised_prediction",
           "masked_mse", "velocity_mse", "acceleration_mse", "path_mse", "feature_weights", "OBJECT_CONVENTION",
           "RECIPE"]

OBJECT_CONVENTION = "arctic"  # p' = R p + t, the top part first turned about (0, 0, -1): our generator's posing
CONTACT_DISTANCE = 0.02
LR = 1e-3
TRANSLATION_WEIGHT = 10.0  # w_t
DM_WEIGHT = 30.0  # w_dm
INPUT_GAIN = 5.0  # x_t embedding weights x this at initialisation (build)
TRANSLATION_GAIN = 30.0  # and the translation columns x this again
VELOCITY_WEIGHT = 2.0  # w_vel
ACCELERATION_WEIGHT = 5.0  # w_acc of the calming phase (the shipped file's); 9 stopped the object in a whole run (QUALITY.md)
# w_path: an object left where it starts costs 0.41 on the training set (L_diff ends near 0.1). Whole runs moved
# the object on 19 % of the frames without L_path, 67 % at 30 and 44 % at 10 (36 % in the data): QUALITY.md
PATH_WEIGHT = 10.0
CALM_LR = 3e-4
DENOISE_RECIPE = (f"L_diff (translations x{TRANSLATION_WEIGHT:g}) + {VELOCITY_WEIGHT:g} L_vel + "
                  f"{PATH_WEIGHT:g} L_path (object translation from its first frame) + {DM_WEIGHT:g} L_dm + "
                  f"L_ro, lr {LR:.0e} cosine; residual branches and translation outputs started at zero, inputs "
                  f"x{INPUT_GAIN:g} and translation inputs x{TRANSLATION_GAIN:g} more")
CALM_RECIPE = f"+ {ACCELERATION_WEIGHT:g} L_acc at lr {CALM_LR:.0e} constant (texthom_calm)"
RECIPE = f"{DENOISE_RECIPE}; then {CALM_RECIPE}"  # the manifest's words


def object_condition(global_feat, contact, scale, centroid):
    """F [B, 2052] = [g | contact map | s_obj | centroid]."""
    return torch.cat([global_feat, contact, scale[:, None], centroid], 1)


def global_features(pointfeat, table):
    """The PointNet global feature [K, 1024] of every object of a train.data.ObjectTable."""
    with torch.no_grad():
        return pointfeat.eval()(table.normalized)[:, 0, :pointfeat.global_dim]


def build(d, layers, ffn, heads, clip_dim):
    """The release's network, initialised to pass each token's x_t straight to the heads.

    With PyTorch's default initialisation every post-LN layer adds attention and FFN
    outputs as large as its input, and the frame and agent codes (norm ~10) outweigh the
    x_t embedding (~4): the heads see little of x_t, and a model trained so for 1800 steps
    ignored it (x̂0 as wrong at t = 0 as at t = 900: one mean motion per prompt, see
    evaluate/denoising.py). So the residual branches start at zero (each layer starts as
    LayerNorm of its input) and the input layers INPUT_GAIN x larger; learning the
    identity at t = 0 on one batch then reached a 8x lower error in 60 steps.
    Translations (metres, std 6-18 cm) were still hardly read: their columns start
    TRANSLATION_GAIN x larger and their output rows at zero (the default rows start
    with ~1 m errors to unlearn); learning the identity (t = 0) on the whole training
    set, the object's translation error after 50 steps fell from 30 cm to 9 cm."""
    torch.manual_seed(0)
    net = TextHOM(hand_nfeats=99, obj_nfeats=10, latent_dim=d, ff_size=ffn, num_layers=layers, num_heads=heads,
                  dropout=0.0, clip_dim=clip_dim)
    zero_residual_branches(net.seqTransEncoder)
    with torch.no_grad():
        for embed in (net.init_fc_lhand, net.init_fc_rhand, net.init_fc_obj):
            embed.fc.weight.mul_(INPUT_GAIN)
            embed.fc.weight[:, :3] *= TRANSLATION_GAIN
        for head in (net.out_fc_lhand, net.out_fc_rhand, net.out_fc_obj):
            head.fc.weight[:3] = 0.0
            head.fc.bias[:3] = 0.0
    return net


def zero_residual_branches(encoder):
    """Each post-LN layer of ``encoder`` starts as LayerNorm of its input (attention and
    FFN outputs zero), so that the input embedding reaches the heads (build)."""
    with torch.no_grad():
        for layer in encoder.layers:
            layer.self_attn.out_proj.weight.zero_()
            layer.linear2.weight.zero_()


@contextlib.contextmanager
def bfloat16_matmuls(encoder):
    """Within the block every layer of ``encoder`` runs its matmuls in bfloat16 (CPU autocast;
    the weights, the residual stream and the LayerNorms stay float32): the default model's
    first 100 steps took 0.8 s each against 1.5 on this project's machine (AVX512-BF16), their
    losses within 2 % of float32's. The input layers and heads stay float32: x_t's and x̂0's
    translations are metres read to the mm."""
    layers = list(encoder.layers)
    for layer in layers:
        layer.forward = torch.autocast("cpu", dtype=torch.bfloat16)(layer.forward)
    try:
        yield
    finally:
        for layer in layers:
            del layer.forward  # the class's forward again


def masked_mse(pred, target, mask, weights):
    err = ((pred - target) ** 2) * weights
    return (err * mask[..., None]).sum() / (mask.sum() * pred.shape[-1]).clamp(min=1)


def difference_mse(pred, target, mask, weights, order):
    """masked_mse of the order-th frame differences, over runs of order + 1 valid frames."""
    for _ in range(order):
        pred, target, mask = pred[:, 1:] - pred[:, :-1], target[:, 1:] - target[:, :-1], mask[:, 1:] & mask[:, :-1]
    return masked_mse(pred, target, mask, weights)


def velocity_mse(pred, target, mask, weights):
    return difference_mse(pred, target, mask, weights, 1)


def acceleration_mse(pred, target, mask, weights):
    return difference_mse(pred, target, mask, weights, 2)


def path_mse(pred_obj, target_obj, mask):
    """masked_mse of the object's translation relative to its first frame (where it went)."""
    def way(x):
        return x[..., :3] - x[:, :1, :3]
    return masked_mse(way(pred_obj), way(target_obj), mask, torch.ones(3))


def feature_weights(n, translation_weight):
    w = torch.ones(n)
    w[:3] = translation_weight
    return w


def noised_prediction(model, schedule, b, global_feat, gen, t_max=None):
    """(predictions (left, right, object), t) of the model on the batch noised at random t < t_max."""
    bsz = b["x_obj"].shape[0]
    t = torch.randint(0, t_max or schedule.T, (bsz,), generator=gen)
    xs = []
    for key in ("x_lhand", "x_rhand", "x_obj"):
        eps = torch.randn(b[key].shape, generator=gen)
        xs.append(schedule.q_sample(b[key], t, eps))
    feat = object_condition(global_feat[b["obj"]], b["contact"], b["scale"], b["centroid"])
    preds = model(xs[0], xs[1], xs[2], feat, t, b["c_text"], b["valid_l"], b["valid_r"], b["valid"])
    return preds, t


def distance_loss(hands, preds, b, sel):
    """L_dm and L_ro over present hands."""
    pts, top = b["points"][:, sel], b["top"][:, sel]
    posed_pred = transform_object_points(preds[2], pts, OBJECT_CONVENTION, top)   # [B, L, P, 3]
    posed_gt = transform_object_points(b["x_obj"], pts, OBJECT_CONVENTION, top)
    r_obj_pred, r_obj_gt = rot6d_to_rotmat(preds[2][..., 3:9]), rot6d_to_rotmat(b["x_obj"][..., 3:9])
    dm, ro, n_dm, n_ro = 0.0, 0.0, 0, 0
    for k, (side, key, mask) in enumerate((("left", "x_lhand", "valid_l"), ("right", "x_rhand", "valid_r"))):
        m = b[mask]
        if not bool(m.any()):
            continue
        j_pred, j_gt = hands[side].joints(preds[k][m]), hands[side].joints(b[key][m])   # [M, 21, 3]
        # Only the few per cent of (joint, point) pairs nearer than CONTACT_DISTANCE count: the
        # distances of those alone (the full cdist with its gradient cost a tenth of a step).
        p_pred, p_gt = posed_pred[m], posed_gt[m]   # [M, P, 3]
        with torch.no_grad():
            frame, joint, point = (torch.cdist(j_gt, p_gt) < CONTACT_DISTANCE).nonzero(as_tuple=True)
        d_pred = (j_pred[frame, joint] - p_pred[frame, point]).norm(dim=-1)
        d_gt = (j_gt[frame, joint] - p_gt[frame, point]).norm(dim=-1)
        dm = dm + ((d_pred - d_gt) ** 2).sum()
        n_dm += int(frame.numel())
        rel_pred = r_obj_pred[m].transpose(-1, -2) @ rot6d_to_rotmat(preds[k][m][..., 3:9])
        rel_gt = r_obj_gt[m].transpose(-1, -2) @ rot6d_to_rotmat(b[key][m][..., 3:9])
        ro = ro + ((rel_pred - rel_gt) ** 2).sum()
        n_ro += int(m.sum()) * 9
    return dm / max(n_dm, 1), ro / max(n_ro, 1)


def train(work, model, data, global_feat, hands, steps, batch, seed, calm=False, points_per_step=256,
          bfloat16=False):
    """One phase (module docstring) of ``steps`` steps: denoising (stage "texthom"), or with
    ``calm`` the calming fine-tune of the network that phase made (stage "texthom_calm");
    ``bfloat16``: the encoder's matmuls in bfloat16 (bfloat16_matmuls)."""
    schedule = Schedule()
    optimizer = torch.optim.AdamW(model.parameters(), lr=CALM_LR if calm else LR, weight_decay=0.0)
    w_hand, w_obj = feature_weights(99, TRANSLATION_WEIGHT), feature_weights(10, TRANSLATION_WEIGHT)
    acceleration_weight = ACCELERATION_WEIGHT if calm else 0.0

    def step_fn(step, rng, gen):
        b = data.batch(rng, batch)
        preds, _ = noised_prediction(model, schedule, b, global_feat, gen)
        parts = ((preds[0], b["x_lhand"], b["valid_l"], w_hand), (preds[1], b["x_rhand"], b["valid_r"], w_hand),
                 (preds[2], b["x_obj"], b["valid"], w_obj))
        diff = sum(masked_mse(*part) for part in parts)
        vel = sum(velocity_mse(*part) for part in parts)
        acc = sum(acceleration_mse(*part) for part in parts)
        path = path_mse(preds[2], b["x_obj"], b["valid"])
        sel = torch.randperm(b["points"].shape[1], generator=gen)[:points_per_step]
        dm, ro = distance_loss(hands, preds, b, sel)
        loss = diff + VELOCITY_WEIGHT * vel + acceleration_weight * acc + PATH_WEIGHT * path + DM_WEIGHT * dm + ro
        return {"loss": loss, "diff": diff, "vel": vel, "acc": acc, "path": path, "dm": dm, "ro": ro}

    precision = ", encoder matmuls in bfloat16" if bfloat16 else ""
    with bfloat16_matmuls(model.seqTransEncoder) if bfloat16 else contextlib.nullcontext():
        if calm:
            return loop.run(work, "texthom_calm", model, optimizer, steps, step_fn, seed, log_every=25,
                            recipe=f"{DENOISE_RECIPE} {CALM_RECIPE}, batch {batch}{precision}")
        warm = max(1, steps // 50)
        return loop.run(work, "texthom", model, optimizer, steps, step_fn, seed, schedule=loop.cosine(steps, warm),
                        log_every=25, recipe=f"{DENOISE_RECIPE}, batch {batch}{precision}")
