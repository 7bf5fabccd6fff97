"""Stage 5: the hand refiner, trained on the frozen diffusion model's outputs.

Inputs are the diffusion model's x0 predictions from the ground truth noised at a random
step t < t_max (one network pass, instead of a full 1000-step sampling per example:
the refiner sees coarse motion with the errors the denoiser makes, at a fraction of the
cost), assembled exactly as at inference (reference.refiner.assemble_refiner_input:
coarse hand, its 21 joints, their attention to the nearest posed object point, point
norms, contact map). Losses (architecture.md section 12), over valid frames:

    L = L_simple + w_penet L_penet + w_contact L_contact
    L_simple   MSE to the ground-truth hand vectors (translations weighted as in motion.py)
    L_penet    mean squared depth of refined hand vertices (a fixed subset) below the
               object surface: depth = max(0, -(v - p) . n), p the nearest posed object
               point, n its posed outward normal
    L_contact  L1 distance of refined joints that are within 2 cm of the object to
               their nearest object point
The object pose stays the coarse one (the refiner changes hands only).
"""

import torch

from reference.refiner import Refiner, assemble_refiner_input, rot6d_to_rotmat, transform_object_points
from reference.diffusion import Schedule

from . import loop, motion

__all__ = ["build", "train", "refiner_inputs"]


def build(d, layers, ffn, heads, num_points):
    torch.manual_seed(1)
    return Refiner(hand_input_nfeats=99 + 63 + 63 + 2 * num_points, latent_dim=d, ff_size=ffn, num_layers=layers,
                   num_heads=heads, dropout=0.0)


def refiner_inputs(hands, coarse, posed, contact, valid_l, valid_r):
    """Refiner inputs per hand [B, L, 2273] from coarse (left, right) vectors (zero where absent)."""
    out = []
    for side, x, m in (("left", coarse[0], valid_l), ("right", coarse[1], valid_r)):
        inp = torch.zeros(*x.shape[:2], 99 + 126 + 2 * posed.shape[2])
        if bool(m.any()):
            joints = hands[side].joints(x[m])  # [M, 21, 3]
            # One frame per row (each row has its own sequence's contact map).
            rows = assemble_refiner_input(x[m][:, None], joints[:, None], posed[m][:, None], contact[m.nonzero()[:, 0]])
            inp[m] = rows[:, 0]
        out.append(inp)
    return out


def surface_terms(hands, side, x, posed, normals, rot, vertex_idx):
    """(mean squared penetration depth, mean L1 pull of near joints) for hand vectors x [M, 99]."""
    verts = hands[side].vertices(x, vertex_idx)              # [M, V', 3]
    d = torch.cdist(verts, posed)                             # [M, V', N]
    nearest = d.argmin(-1)
    p = torch.gather(posed, 1, nearest[..., None].expand(-1, -1, 3))
    n = torch.gather(normals @ rot.transpose(-1, -2), 1, nearest[..., None].expand(-1, -1, 3))
    depth = torch.relu(-((verts - p) * n).sum(-1))
    j = hands[side].joints(x)
    dj = torch.cdist(j, posed).min(-1).values                # [M, 21]
    near = dj < motion.CONTACT_DISTANCE
    pull = (dj * near).sum() / near.sum().clamp(min=1)
    return (depth ** 2).mean(), pull


def train(work, refiner, texthom, data, global_feat, hands, steps, batch, seed, lr=2e-4, t_max=400,
          translation_weight=10.0, penet_weight=1e3, contact_weight=0.5, vertices_per_step=256):
    schedule = Schedule()
    optimizer = torch.optim.AdamW(refiner.parameters(), lr=lr)
    texthom.eval()
    w_hand = motion.feature_weights(99, translation_weight)
    num_vertices = hands["right"].num_vertices

    def step_fn(step, rng, gen):
        b = data.batch(rng, batch)
        with torch.no_grad():
            preds, _ = motion.noised_prediction(texthom, schedule, b, global_feat, gen, t_max)
            posed = transform_object_points(preds[2], b["points"], motion.OBJECT_CONVENTION, b["top"])  # [B, L, N, 3]
            inputs = refiner_inputs(hands, preds, posed, b["contact"], b["valid_l"], b["valid_r"])
            rot = rot6d_to_rotmat(preds[2][..., 3:9])
        out_l, out_r = refiner(inputs[0], inputs[1], b["valid_l"], b["valid_r"])
        vidx = torch.randperm(num_vertices, generator=gen)[:vertices_per_step]
        simple, penet, pull = 0.0, 0.0, 0.0
        for side, out, key, mask in (("left", out_l, "x_lhand", "valid_l"), ("right", out_r, "x_rhand", "valid_r")):
            m = b[mask]
            if not bool(m.any()):
                continue
            simple = simple + motion.masked_mse(out, b[key], m, w_hand)
            normals = b["normals"][m.nonzero()[:, 0]]
            pen, pl = surface_terms(hands, side, out[m], posed[m], normals, rot[m], vidx)
            penet, pull = penet + pen, pull + pl
        loss = simple + penet_weight * penet + contact_weight * pull
        return {"loss": loss, "simple": simple, "penet": penet, "contact": pull}

    return loop.run(work, "refiner", refiner, optimizer, steps, step_fn, seed, schedule=loop.cosine(steps, steps // 50),
                    log_every=25)
