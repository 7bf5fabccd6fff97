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

Four phases: a warm-up on the passes that name a direction (stage "texthom_warm", below),
then the network learns to denoise without L_acc (w_acc = 0, lr LR on a cosine schedule;
with L_acc from the start it first learnt a mean motion and was far behind after 1800
steps), then a short calming phase (stage "texthom_calm") fine-tunes it with w_acc at a
constant CALM_LR, and last the two hand heads are refit in closed form on what the
encoder outputs (stage "texthom_heads", refit_heads: the hands' translations the phases
before leave tens of centimetres off). With ``bfloat16`` the first three run the encoder
layers' matmuls in bfloat16 (bfloat16_matmuls; train_default.py --bfloat16).

The object condition F = [PointNet global feature | ground-truth contact map | scale |
centroid] (the sampled contact map replaces the ground truth at inference), the text
feature c_text from the frozen text encoder.

The direction a pass names. A pass's sideways path is sign(text) x profile(frame), the
profile running from one hand's side to the other's: a product of text and frame, which a
text-only offset cannot approach (its gradient is zero), and which whole runs of the recipe
above never learnt (models/QUALITY.md, "The direction is a product of text and time").
Three things make it learnt:
  * the network starts with its residual branches non-zero (build): from zero each of
    out_proj, linear2 and the translation rows had a gradient proportional to the others;
  * c_text's component along the axis between the two directions' mean features is
    DIRECTION_GAIN x larger in the motion stage's training (amplified; folded into
    embed_text's weight at the end, fold_amplification, so the file takes c_text as it is):
    at its own size it is too small a part of c_text to be found;
  * a warm-up phase (stage "texthom_warm", warm) of L_path on direction-naming passes
    alone, and in both phases after it DIRECTION_WEIGHT x L_path of an extra
    DIRECTION_BATCH of them every step: without it the full recipe wore a learnt
    direction down to a sixth in 300 steps.
"""

import contextlib
import copy
import time

import numpy as np
import torch

from reference.diffusion import Schedule
from reference.refiner import rot6d_to_rotmat, transform_object_points
from reference.texthom import TextHOM

from . import loop, text_encoder

__all__ = ["object_condition", "global_features", "build", "direction_axis", "amplified",
           "fold_amplification", "warm", "train", "head_inputs", "refit_heads", "noised_prediction", "masked_mse",
           "velocity_mse", "acceleration_mse", "path_mse", "feature_weights", "OBJECT_CONVENTION", "RECIPE"]

OBJECT_CONVENTION = "arctic"  # p' = R p + t, the top part first turned about (0, 0, -1): our generator's posing
CONTACT_DISTANCE = 0.02
LR = 1e-3
TRANSLATION_WEIGHT = 10.0  # w_t
DM_WEIGHT = 30.0  # w_dm
INPUT_GAIN = 5.0  # x_t embedding weights x this at initialisation (build)
TRANSLATION_GAIN = 1.0  # and the translation columns x this again (30 until the file of 21 December)
BRANCH_GAIN = 0.5  # linear2's Xavier gain at initialisation (build)
HEAD_TRANSLATION_STD = 0.05  # the heads' translation rows at initialisation (build)
DIRECTION_GAIN = 3.0  # c_text's component along the direction axis, x this (amplified)
DIRECTION_WARM_LR = 1e-3  # the warm-up phase (warm): L_path on direction-naming passes alone, lr constant
DIRECTION_WEIGHT = 30.0  # in both phases after it, L_path of DIRECTION_BATCH direction-naming passes x this
DIRECTION_BATCH = 16
HEAD_RIDGE = 1e-2  # refit_heads' ridge (its features: ~60 000 frames of 384)
HEAD_SMOOTHING = (0.5, 1.0)  # refit_heads' weights of the hands' first and second frame differences
VELOCITY_WEIGHT = 2.0  # w_vel
ACCELERATION_WEIGHT = 5.0  # w_acc of the calming phase (the shipped file's); 9 stopped the object in a whole run (QUALITY.md)
# w_path: an object left where it starts costs 0.41 on the training set (L_diff ends near 0.1). Whole runs moved
# the object on 19 % of the frames without L_path, 67 % at 30 and 44 % at 10 (36 % in the data): QUALITY.md
PATH_WEIGHT = 10.0
CALM_LR = 3e-4
WARM_RECIPE = (f"L_path on direction-naming passes alone, lr {DIRECTION_WARM_LR:.0e} constant (texthom_warm); "
               f"c_text's direction component x{DIRECTION_GAIN:g} in every phase (folded into embed_text)")
DENOISE_RECIPE = (f"L_diff (translations x{TRANSLATION_WEIGHT:g}) + {VELOCITY_WEIGHT:g} L_vel + "
                  f"{PATH_WEIGHT:g} L_path (object translation from its first frame) + {DM_WEIGHT:g} L_dm + "
                  f"L_ro + {DIRECTION_WEIGHT:g} L_path of {DIRECTION_BATCH} direction-naming passes, lr {LR:.0e} "
                  f"cosine; residual branches Xavier (linear2 x{BRANCH_GAIN:g}), translation outputs "
                  f"N(0, {HEAD_TRANSLATION_STD:g}), inputs x{INPUT_GAIN:g} and translation inputs "
                  f"x{TRANSLATION_GAIN:g} more")
CALM_RECIPE = f"+ {ACCELERATION_WEIGHT:g} L_acc at lr {CALM_LR:.0e} constant (texthom_calm)"
HEADS_RECIPE = (f"the hand heads refit by ridge least squares (ridge {HEAD_RIDGE:g}; frame differences x"
                f"{HEAD_SMOOTHING[0]:g}, second x{HEAD_SMOOTHING[1]:g}) on the encoder's outputs, weights float16, "
                "bias fit to them (texthom_heads)")
RECIPE = f"{WARM_RECIPE}; then {DENOISE_RECIPE}; then {CALM_RECIPE}; then {HEADS_RECIPE}"  # the manifest's words


def object_condition(global_feat, contact, scale, centroid):
    """F [B, 2052] = [g | contact map | s_obj | centroid]."""
    return torch.cat([global_feat, contact, scale[:, None], centroid], 1)


def global_features(pointfeat, table):
    """The PointNet global feature [K, 1024] of every object of a train.data.ObjectTable."""
    with torch.no_grad():
        return pointfeat.eval()(table.normalized)[:, 0, :pointfeat.global_dim]


def build(d, layers, ffn, heads, clip_dim):
    """The release's network, initialised so that each token's x_t reaches the heads and the
    direction a pass names can be learnt.

    With PyTorch's default initialisation the frame and agent codes (norm ~10) outweigh
    the x_t embedding (~4), and a model trained so for 1800 steps ignored x_t: so the input
    layers start INPUT_GAIN x larger, and the translation columns (metres, std 6-18 cm)
    TRANSLATION_GAIN x more. The residual branches start small but not at zero (attention
    out_proj Xavier-uniform, linear2 Xavier-uniform x BRANCH_GAIN, the heads' translation
    rows N(0, HEAD_TRANSLATION_STD)): the shipped file of 20 December started them at zero,
    from where a text-and-frame product (the module docstring) was not learnt even from a
    clean direction signal in 200 steps, and the same signal was learnt in 100 from this
    start (models/QUALITY.md)."""
    torch.manual_seed(0)
    net = TextHOM(hand_nfeats=99, obj_nfeats=10, latent_dim=d, ff_size=ffn, num_layers=layers, num_heads=heads,
                  dropout=0.0, clip_dim=clip_dim)
    with torch.no_grad():
        for layer in net.seqTransEncoder.layers:
            torch.nn.init.xavier_uniform_(layer.self_attn.out_proj.weight)
            torch.nn.init.xavier_uniform_(layer.linear2.weight, gain=BRANCH_GAIN)
        for embed in (net.init_fc_lhand, net.init_fc_rhand, net.init_fc_obj):
            embed.fc.weight.mul_(INPUT_GAIN)
            embed.fc.weight[:, :3] *= TRANSLATION_GAIN
        for head in (net.out_fc_lhand, net.out_fc_rhand, net.out_fc_obj):
            head.fc.weight[:3].normal_(0.0, HEAD_TRANSLATION_STD)
            head.fc.bias[:3] = 0.0
    return net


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


def direction_axis(data):
    """(unit axis [C] from the mean c_text of the passes named left hand first to that of those
    named right hand first, indices of the direction-naming sequences); (None, []) when the
    data does not name both directions (a smoke-size dataset)."""
    named = np.array([text_encoder.direction(t) for t in data.text])
    first_right, first_left = np.flatnonzero(named == 1), np.flatnonzero(named == 2)
    if len(first_right) == 0 or len(first_left) == 0:
        return None, []
    axis = data.c_text[first_right].mean(0) - data.c_text[first_left].mean(0)
    return axis / axis.norm(), np.flatnonzero(named > 0)


def amplified(data, axis):
    """``data`` (a shallow copy) with c_text's component along ``axis`` DIRECTION_GAIN x larger."""
    out = copy.copy(data)
    out.c_text = data.c_text + (DIRECTION_GAIN - 1.0) * (data.c_text @ axis)[:, None] * axis[None]
    return out


def fold_amplification(model, axis):
    """embed_text's weight W -> W (I + (DIRECTION_GAIN - 1) axis axis^T): the network trained on
    amplified c_text, taking c_text as the text encoder gives it."""
    with torch.no_grad():
        w = model.embed_text.weight
        w.add_((DIRECTION_GAIN - 1.0) * torch.outer(w @ axis, axis))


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


def directed_path(model, schedule, data, global_feat, directed, batch, rng, gen):
    """L_path of ``batch`` direction-naming sequences (indices ``directed``) noised at random t."""
    b = data.batch(rng, min(batch, len(directed)), among=directed)
    preds, _ = noised_prediction(model, schedule, b, global_feat, gen)
    return path_mse(preds[2], b["x_obj"], b["valid"])


def encoder_precision(model, bfloat16):
    return bfloat16_matmuls(model.seqTransEncoder) if bfloat16 else contextlib.nullcontext()


def warm(work, model, data, global_feat, directed, steps, batch, seed, bfloat16=False):
    """The warm-up phase (stage "texthom_warm"): L_path on the direction-naming sequences
    ``directed`` alone (``data`` amplified), from which the product is learnt in 100 steps."""
    schedule = Schedule()
    optimizer = torch.optim.AdamW(model.parameters(), lr=DIRECTION_WARM_LR, weight_decay=0.0)

    def step_fn(step, rng, gen):
        return {"loss": directed_path(model, schedule, data, global_feat, directed, batch, rng, gen)}

    precision = ", encoder matmuls in bfloat16" if bfloat16 else ""
    with encoder_precision(model, bfloat16):
        return loop.run(work, "texthom_warm", model, optimizer, steps, step_fn, seed, log_every=25,
                        recipe=f"{WARM_RECIPE}, batch {batch}{precision}")


def head_inputs(model, schedule, b, global_feat, gen):
    """[B, L, F] inputs of the left and right hand heads of the model (eval mode, no
    gradient) on the batch noised at random t, as ``noised_prediction`` noises it."""
    heads = (model.out_fc_lhand.fc, model.out_fc_rhand.fc)
    seen = []
    hooks = [h.register_forward_pre_hook(lambda module, args: seen.append(args[0].transpose(0, 1))) for h in heads]
    try:
        with torch.no_grad():
            noised_prediction(model, schedule, b, global_feat, gen)
    finally:
        for hook in hooks:
            hook.remove()
    return seen


def refit_heads(model, data, global_feat, batches, batch, seed, storage=torch.float16):
    """The last phase (stage "texthom_heads"): each hand head, a linear layer, set to the
    ridge least-squares fit of x0 on its inputs over ``batches`` training batches noised at
    random t as in training, the encoder as trained, with the frame differences of its
    output weighted HEAD_SMOOTHING (first, second) as L_vel and L_acc weigh them. Gradient
    steps leave the hand heads far from that fit: the encoder's outputs vary little between
    frames (a per-dimension std of ~0.12 after its last LayerNorm), so reading metres from
    them takes weights ~25x those Adam had reached, and the shipped network of 21 December
    put every hand on the object from the first frame, some 35 cm from the rest pose every
    sequence starts in (models/QUALITY.md). The object head stays as trained: refit, it made
    the object creep (moving on 76 % of the frames, the data 34 %), and smoothed to the
    data's share its path halved. The weights are rounded to ``storage`` (train_default's
    files store float16) and the bias fit after. Returns the stage's record: the heads' MSE
    (over valid frames and features) on ``batches`` other batches before and after."""
    t0 = time.time()
    schedule = Schedule()
    model.eval()
    agents = (("x_lhand", "valid_l", model.out_fc_lhand.fc), ("x_rhand", "valid_r", model.out_fc_rhand.fc))

    def passes(stage, smooth=False):
        """Per batch and head, (rows [N, F + 1], targets [N, O]): the valid frames, then with
        ``smooth`` their frame differences of each order, weighted as in training."""
        for step in range(batches):
            rng, gen = loop.step_generators(seed, stage, step)
            b = data.batch(rng, batch)
            inputs = head_inputs(model, schedule, b, global_feat, gen)
            rows = []
            for h, (key, mask, _) in zip(inputs, agents):
                x = torch.cat([h, h.new_ones(h.shape[:2] + (1,))], 2).double()
                y, m = b[key].double(), b[mask]
                xs, ys = [x[m]], [y[m]]
                for weight in HEAD_SMOOTHING if smooth else ():
                    x, y, m = x[:, 1:] - x[:, :-1], y[:, 1:] - y[:, :-1], m[:, 1:] & m[:, :-1]
                    scale = weight ** 0.5
                    xs.append(scale * x[m])
                    ys.append(scale * y[m])
                rows.append((torch.cat(xs), torch.cat(ys)))
            yield rows

    def weights():
        return [torch.cat([head.weight.T, head.bias[None]], 0).detach().double() for _, _, head in agents]

    def errors(weight_sets):
        """{key: MSE} of each of ``weight_sets`` ([per head [F + 1, O]]) on the check batches,
        read once for all of them."""
        sums = np.zeros((len(weight_sets), len(agents)))
        counts = np.zeros(len(agents))
        for rows in passes("texthom_heads_check"):
            for k, (x, y) in enumerate(rows):
                for j, ws in enumerate(weight_sets):
                    sums[j, k] += float(((x @ ws[k] - y) ** 2).sum())
                counts[k] += y.numel()
        return [{key: float(s / max(c, 1)) for (key, _, _), s, c in zip(agents, row, counts)} for row in sums]

    trained = weights()
    gram = [0.0] * len(agents)
    cross = [0.0] * len(agents)
    for rows in passes("texthom_heads", smooth=True):
        for k, (x, y) in enumerate(rows):
            gram[k] = gram[k] + x.T @ x
            cross[k] = cross[k] + x.T @ y
    with torch.no_grad():
        for (_, _, head), g, c in zip(agents, gram, cross):
            w = torch.linalg.solve(g + HEAD_RIDGE * torch.eye(len(g), dtype=g.dtype), c)
            # The weights as the file stores them, and the bias fit to those: rounded alone,
            # weights this large moved the hands' translations by up to 5 mm.
            weight = w[:-1].T.to(storage).double()
            head.weight.copy_(weight)
            head.bias.copy_((c[-1] - weight @ g[-1, :-1]) / g[-1, -1])
    before, after = errors([trained, weights()])
    final = {f"{key} {when}": v for when, e in (("before", before), ("after", after)) for key, v in e.items()}
    record = {"steps": batches, "seconds": round(time.time() - t0, 1), "history": [], "final": final}
    loop.log("texthom_heads", "refit on %d batches; MSE before -> after: %s" % (batches, ", ".join(
        f"{key} {before[key]:.4g} -> {after[key]:.4g}" for key in before)))
    return record


def train(work, model, data, global_feat, hands, steps, batch, seed, calm=False, points_per_step=256,
          bfloat16=False, directed=()):
    """One phase (module docstring) of ``steps`` steps: denoising (stage "texthom"), or with
    ``calm`` the calming fine-tune of the network that phase made (stage "texthom_calm");
    ``directed``: the direction-naming sequences of ``data`` (amplified) for the direction
    term; ``bfloat16``: the encoder's matmuls in bfloat16 (bfloat16_matmuls)."""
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
        direction = (directed_path(model, schedule, data, global_feat, directed, DIRECTION_BATCH, rng, gen)
                     if len(directed) else torch.zeros(()))
        loss = (diff + VELOCITY_WEIGHT * vel + acceleration_weight * acc + PATH_WEIGHT * path + DM_WEIGHT * dm + ro
                + DIRECTION_WEIGHT * direction)
        return {"loss": loss, "diff": diff, "vel": vel, "acc": acc, "path": path, "dm": dm, "ro": ro,
                "direction": direction}

    precision = ", encoder matmuls in bfloat16" if bfloat16 else ""
    with encoder_precision(model, bfloat16):
        if calm:
            return loop.run(work, "texthom_calm", model, optimizer, steps, step_fn, seed, log_every=25,
                            recipe=f"{DENOISE_RECIPE} {CALM_RECIPE}, batch {batch}{precision}")
        warm_up = max(1, steps // 50)
        return loop.run(work, "texthom", model, optimizer, steps, step_fn, seed, schedule=loop.cosine(steps, warm_up),
                        log_every=25, recipe=f"{DENOISE_RECIPE}, batch {batch}{precision}")
