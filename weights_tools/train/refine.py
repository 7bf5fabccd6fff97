"""Stage 5: the hand refiner, trained on motion sampled by the frozen diffusion model.

Inputs are what the refiner meets at inference: coarse motion sampled from noise by the
frozen diffusion model (DDIM, SAMPLE_STEPS respaced steps, the training example's
condition, ground-truth contact map and length; each sampled batch serves SAMPLE_REUSE
steps, sampling being most of a step's cost), assembled exactly as at inference
(reference.refiner.assemble_refiner_input: coarse hand, its 21 joints, their attention to
the nearest posed object point, point norms, contact map).

A sampled motion is not a noisy copy of its training example: its object moves along its
own path, on its own timing, and the refiner sees the object only through point norms and
per-joint nearest points, so it cannot learn where the ground truth's hand would be
(measured: regressing to the ground truth carried along with the sampled object did not
lower its error in 200 steps). What it can learn is a local correction, so it is trained
as one. Losses (architecture.md section 12 names L_simple, L_penet, L_contact), over valid
frames:

    L = L_keep + w_vel L_vel + L_grasp + w_penet L_penet + w_contact L_contact
    L_keep     MSE to the coarse hand vectors (translations x10): move only as needed
    L_vel      MSE of frame-to-frame differences to the coarse hand's (adds no jitter)
    L_grasp    MSE of the 15 finger rotations (rot6d) to the ground truth's at the frame
               that dynamic time warping of the two object motions matches
               (``align_frames``): the grasp's finger shape; weight 1 on the frames where
               the sampled object moves, FAR_WEIGHT elsewhere
    L_penet    mean over frames of the squared depth of the deepest refined hand vertex
               (of a random subset) below the object surface: depth = max(0, -(v - p) . n),
               p the nearest posed object point, n its posed outward normal
    L_contact  on frames where the sampled object moves (a point faster than 3 cm/s:
               the evaluation's must-hold frames) and the coarse hand is within 5 cm of
               it, the mean distance of the refined hand's 3 fingertips nearest the object
               to the object (gated on the coarse hand: a refined hand cannot escape it by
               moving away)
The object pose stays the coarse one (the refiner changes hands only).

Initialisation (build, then standardize_hand_inputs): the hand's own input features (coarse
vector, joints, per-joint attention to the nearest object point) are metres and their
squares, whose useful variation is millimetres: with PyTorch's default input layer they
reached the network far below the frame codes, and a refiner trained so could not see how
deep a hand was: on the held-out frames where the object moves, the coarse hand was inside
it on 84 %, and that refiner moved it 1 cm or further away on 72 %. So these input columns
are standardised on one batch of sampled motion (x INPUT_GAIN), and the residual branches
start at zero (zero_residual_branches), so that those inputs reach the heads.
"""

import functools

import numpy as np
import torch

from reference.diffusion import Schedule, texthom_denoiser
from reference.refiner import Refiner, assemble_refiner_input, rot6d_to_rotmat, transform_object_points

from evaluate import physical

from . import loop, motion

__all__ = ["build", "zero_residual_branches", "standardize_hand_inputs", "train", "refiner_inputs", "sample_coarse", "align_frames",
           "aligned_hands", "holding_frames", "RECIPE"]


def build(d, layers, ffn, heads, num_points):
    torch.manual_seed(1)
    net = Refiner(hand_input_nfeats=99 + 63 + 63 + 2 * num_points, latent_dim=d, ff_size=ffn, num_layers=layers,
                  num_heads=heads, dropout=0.0)
    # Output offsets start at zero: training starts from "keep the coarse hand".
    for p in (*net.out_fc_lhand.parameters(), *net.out_fc_rhand.parameters()):
        torch.nn.init.zeros_(p)
    zero_residual_branches(net.seqTransEncoder)
    return net


def zero_residual_branches(encoder):
    """Each post-LN layer of ``encoder`` starts as LayerNorm of its input (attention and
    FFN outputs zero), so that the input embedding reaches the heads."""
    with torch.no_grad():
        for layer in encoder.layers:
            layer.self_attn.out_proj.weight.zero_()
            layer.linear2.weight.zero_()


def standardize_hand_inputs(net, inputs, masks):
    """Scale the input layers' columns of the hand features (the first HAND_FEATURES) so
    that each reaches the network with std INPUT_GAIN and mean 0 over the valid frames of
    ``inputs`` (left, right) [B, L, F] (``masks`` (left, right) [B, L]); a hand without
    valid frames there keeps its default columns."""
    with torch.no_grad():
        for embed, x, m in zip((net.init_fc_lhand, net.init_fc_rhand), inputs, masks):
            if not bool(m.any()):
                continue
            feats = x[m][:, :HAND_FEATURES]
            weight = embed.fc.weight[:, :HAND_FEATURES]
            weight *= INPUT_GAIN / feats.std(0).clamp(min=SIGMA_FLOOR)
            embed.fc.bias -= weight @ feats.mean(0)


def refiner_inputs(hands, coarse, posed, contact, valid_l, valid_r, rows=128):
    """Refiner inputs per hand [B, L, 2273] from coarse (left, right) vectors (zero where absent).
    Frames go ``rows`` at a time: the input's nearest-point search holds rows x 21 x N x 3 floats."""
    out = []
    for side, x, m in (("left", coarse[0], valid_l), ("right", coarse[1], valid_r)):
        inp = torch.zeros(*x.shape[:2], 99 + 126 + 2 * posed.shape[2])
        if bool(m.any()):
            xm, pm, cm = x[m], posed[m], contact[m.nonzero()[:, 0]]
            joints = hands[side].joints(xm)  # [M, 21, 3]
            # One frame per row (each row has its own sequence's contact map).
            inp[m] = torch.cat([assemble_refiner_input(xm[k:k + rows, None], joints[k:k + rows, None],
                                                       pm[k:k + rows, None], cm[k:k + rows])[:, 0]
                                for k in range(0, len(xm), rows)])
        out.append(inp)
    return out


def sample_coarse(texthom, schedule, b, global_feat, gen):
    """(left, right, object) motion sampled from noise with DDIM (eta 0) on ``schedule``."""
    feat = motion.object_condition(global_feat[b["obj"]], b["contact"], b["scale"], b["centroid"])
    denoise = texthom_denoiser(texthom, feat, b["c_text"], b["valid_l"], b["valid_r"], b["valid"])
    x_T = tuple(torch.randn(b[k].shape, generator=gen) for k in ("x_lhand", "x_rhand", "x_obj"))
    return schedule.sample(denoise, x_T, None, method="ddim")


def align_frames(a, b):
    """For each frame of object motion a [L, 10], the frame of b [L, 10] that dynamic time
    warping matches to it (features: the change since frame 0, translations x10)."""
    def features(x):
        f = (x - x[:1]).numpy().astype(np.float64)
        f[:, :3] *= 10.0
        return f

    fa, fb = features(a), features(b)
    n = len(fa)
    cost = ((fa[:, None, :] - fb[None, :, :]) ** 2).sum(-1)
    acc = np.full((n + 1, n + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        row, prev, c = acc[i], acc[i - 1], cost[i - 1]
        for j in range(1, n + 1):
            row[j] = c[j - 1] + min(prev[j], prev[j - 1], row[j - 1])
    match = np.zeros(n, dtype=np.int64)
    i, j = n, n
    while i > 0:  # back along the cheapest path; the last match of each frame of a is kept
        match[i - 1] = j - 1
        step = int(np.argmin((acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1] if j > 1 else np.inf)))
        i, j = (i - 1, j - 1) if step == 0 else (i - 1, j) if step == 1 else (i, j - 1)
        j = max(j, 1)
    return torch.from_numpy(match)


def aligned_hands(b, coarse_obj):
    """Each hand's ground truth (left, right) [B, L, 99] at the frames ``align_frames`` matches
    to the sampled object motion (zero where a hand is absent)."""
    out = [torch.zeros_like(b["x_lhand"]), torch.zeros_like(b["x_rhand"])]
    for i in range(len(coarse_obj)):
        n = int(b["length"][i])
        match = align_frames(coarse_obj[i, :n], b["x_obj"][i, :n])  # once for both hands
        for t, key, mask in zip(out, ("x_lhand", "x_rhand"), ("valid_l", "valid_r")):
            if bool(b[mask][i].any()):
                t[i, :n] = b[key][i, match]
    return out


def holding_frames(posed, valid, speed=physical.HOLD_SPEED, fps=30.0):
    """[B, L] frames where some posed object point [B, L, N, 3] moves faster than ``speed``
    (m/s): the evaluation's must-hold rule (evaluate/physical.must_hold), batched, with
    forward differences (the last frame takes its predecessor's)."""
    v = (posed[:, 1:] - posed[:, :-1]).norm(dim=-1).max(-1).values * fps
    return (torch.cat([v, v[:, -1:]], 1) > speed) & valid


def nearest_points(a, points, rows=64):
    """Index of the point nearest to each of a [M, K, 3] among points [M, N, 3] (no gradient;
    |a|^2 - 2 a.p + |p|^2 by batched products, ``rows`` at a time)."""
    with torch.no_grad():
        out = []
        for k in range(0, len(a), rows):
            x, p = a[k:k + rows], points[k:k + rows]
            d2 = torch.baddbmm((p * p).sum(-1)[:, None, :], x, p.transpose(1, 2), alpha=-2.0)
            out.append(d2.argmin(-1))
        return torch.cat(out)


def _gather(table, idx):
    return torch.gather(table, 1, idx[..., None].expand(-1, -1, 3))


def joint_distances(hand, x, posed):
    """[M, 21] distance of each joint of hand vectors x [M, 99] to its nearest posed point."""
    joints = hand.joints(x)
    return (joints - _gather(posed, nearest_points(joints, posed))).norm(dim=-1)


def surface_terms(hand, x, posed, normals, rot, vertex_idx, pull_frames):
    """(mean over frames of the squared deepest penetration, mean over the frames marked
    ``pull_frames`` of the distance of the 3 fingertips nearest the object) for hand vectors
    x [M, 99] against posed points [M, N, 3]."""
    verts = hand.vertices(x, vertex_idx)                      # [M, V', 3]
    nearest = nearest_points(verts, posed)
    depth = torch.relu(-((verts - _gather(posed, nearest)) * _gather(normals @ rot.transpose(-1, -2), nearest)).sum(-1))
    tips = joint_distances(hand, x, posed)[:, FINGERTIPS].topk(3, dim=-1, largest=False).values.mean(-1)
    pull = (tips * pull_frames).sum() / pull_frames.sum().clamp(min=1)
    return (depth.max(-1).values ** 2).mean(), pull


HAND_NEAR = 0.05            # L_contact: coarse hands this close to the moving object
HAND_FEATURES = 99 + 63 + 63  # the input's coarse hand, joints and attention (standardised at init)
INPUT_GAIN = 3.0            # their std at init
SIGMA_FLOOR = 1e-3          # features that hardly vary are not blown up
FINGERTIPS = slice(16, 21)  # the 5 tip joints appended after MANO's 16
INIT_BATCH = 32             # sequences standardize_hand_inputs measures
SAMPLE_STEPS = 10           # DDIM steps of the coarse motion it trains on
SAMPLE_REUSE = 2            # training steps per sampled batch
FAR_WEIGHT = 0.1            # L_grasp off must-hold frames
TRANSLATION_WEIGHT = 10.0   # L_keep's
VELOCITY_WEIGHT = 10.0      # w_vel
PENET_WEIGHT = 1e4          # w_penet
CONTACT_WEIGHT = 5.0        # w_contact
# The manifest's words:
RECIPE = (f"hand inputs standardised (x{INPUT_GAIN:g}) at init, residual branches zero; L_keep (to the coarse "
          f"hand, translations x{TRANSLATION_WEIGHT:g}) + {VELOCITY_WEIGHT:g} L_vel + L_grasp (finger rot6d to the "
          f"time-warped ground truth; x{FAR_WEIGHT:g} off must-hold frames) + {PENET_WEIGHT:g} L_penet (deepest vertex "
          f"per frame) + {CONTACT_WEIGHT:g} L_contact (3 fingertips nearest the moving object, coarse hand within "
          f"{HAND_NEAR * 100:g} cm), on DDIM-{SAMPLE_STEPS} samples, each batch {SAMPLE_REUSE} steps")


def train(work, refiner, texthom, data, global_feat, hands, steps, batch, seed, lr=4e-4, vertices_per_step=128,
          surface_rows=384):
    """The refiner trained by the losses above (weights: the constants RECIPE is made of)."""
    sampler = Schedule().respaced(SAMPLE_STEPS)
    optimizer = torch.optim.AdamW(refiner.parameters(), lr=lr)
    texthom.eval()
    w_hand = motion.feature_weights(99, TRANSLATION_WEIGHT)
    w_fingers = torch.zeros(99)
    w_fingers[9:] = 1.0
    num_vertices = hands["right"].num_vertices

    def sampled_inputs(b, gen):
        coarse = sample_coarse(texthom, sampler, b, global_feat, gen)
        posed = transform_object_points(coarse[2], b["points"], motion.OBJECT_CONVENTION, b["top"])  # [B, L, N, 3]
        return coarse, posed, refiner_inputs(hands, coarse, posed, b["contact"], b["valid_l"], b["valid_r"])

    with torch.no_grad():  # a resumed run's snapshot replaces this initialisation
        rng, gen = loop.step_generators(seed, "refiner_init", 0)
        b = data.batch(rng, INIT_BATCH)
        inputs = sampled_inputs(b, gen)[2]
        standardize_hand_inputs(refiner, inputs, (b["valid_l"], b["valid_r"]))
        embed = torch.cat([e(x[m]) for e, x, m in zip((refiner.init_fc_lhand, refiner.init_fc_rhand), inputs,
                                                      (b["valid_l"], b["valid_r"]))])
        codes = refiner.sequence_pos_encoder.rows(slice(0, b["valid"].shape[1]))  # the frame codes added to it
        loop.log("refiner", f"hand inputs standardised on {len(embed)} frames: input embedding std "
                            f"{float(embed.std(0).mean()):.3g} per feature (frame codes rms "
                            f"{float(codes.pow(2).mean().sqrt()):.3g})")

    @functools.lru_cache(maxsize=1)
    def sampled_batch(group):
        """The sampled batch of steps group * SAMPLE_REUSE to (group + 1) * SAMPLE_REUSE - 1,
        drawn by its own generators (a resumed run draws it again, the same)."""
        rng, gen = loop.step_generators(seed, "refiner_sample", group)
        b = data.batch(rng, batch)
        with torch.no_grad():
            coarse, posed, inputs = sampled_inputs(b, gen)
            holding = holding_frames(posed, b["valid"])
            return (b, coarse, posed, inputs, rot6d_to_rotmat(coarse[2][..., 3:9]), aligned_hands(b, coarse[2]),
                    holding, FAR_WEIGHT + (1 - FAR_WEIGHT) * holding.float())

    def step_fn(step, rng, gen):
        b, coarse, posed, inputs, rot, gt, holding, grasp_weight = sampled_batch(step // SAMPLE_REUSE)
        out_l, out_r = refiner(inputs[0], inputs[1], b["valid_l"], b["valid_r"])
        vidx = torch.randperm(num_vertices, generator=gen)[:vertices_per_step]
        terms = dict.fromkeys(("keep", "vel", "grasp", "penet", "contact"), 0.0)
        for k, (side, out, mask) in enumerate((("left", out_l, "valid_l"), ("right", out_r, "valid_r"))):
            m = b[mask]
            if not bool(m.any()):
                continue
            terms["keep"] = terms["keep"] + motion.masked_mse(out, coarse[k], m, w_hand)
            terms["vel"] = terms["vel"] + motion.velocity_mse(out, coarse[k], m, w_hand)
            terms["grasp"] = terms["grasp"] + motion.masked_mse(out, gt[k], grasp_weight * m, w_fingers)
            # The surface terms on a random subset of the frames (their nearest-point search is
            # costly).
            rows = torch.randperm(int(m.sum()), generator=gen)[:surface_rows]
            normals = b["normals"][m.nonzero()[:, 0]]
            with torch.no_grad():
                near = joint_distances(hands[side], coarse[k][m][rows], posed[m][rows]).min(-1).values < HAND_NEAR
            pen, pull = surface_terms(hands[side], out[m][rows], posed[m][rows], normals[rows], rot[m][rows], vidx,
                                      holding[m][rows] & near)
            terms["penet"], terms["contact"] = terms["penet"] + pen, terms["contact"] + pull
        loss = (terms["keep"] + VELOCITY_WEIGHT * terms["vel"] + terms["grasp"] + PENET_WEIGHT * terms["penet"] +
                CONTACT_WEIGHT * terms["contact"])
        return {"loss": loss, **terms}

    return loop.run(work, "refiner", refiner, optimizer, steps, step_fn, seed, schedule=loop.cosine(steps, steps // 50),
                    log_every=25, recipe=f"{RECIPE}, batch {batch}")
