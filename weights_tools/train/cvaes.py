"""Stages 2 and 3: the length CVAE (text -> frames) and PointNet + the contact CVAE
(object + text -> per-point contact), trained as architecture.md section 12 says:
length MSE + KL, contact BCE + Dice + KL. Both condition on the frozen text feature.

The contact decoder's loss is computed on a random subset of the 1024 points each step
(the decoder is per point, so this is an unbiased estimate at a quarter of the cost);
the encoder and PointNet always see all points (max-pooling needs them). PointNet runs
once per distinct object of a batch.
"""

import torch
import torch.nn.functional as F

from reference.cvae import ContactCVAE, LengthCVAE
from reference.pointnet import PointNetFeat

from . import loop

__all__ = ["train_length", "train_contact", "kl_divergence"]


def kl_divergence(mu, logvar):
    """KL(N(mu, sigma^2) || N(0, I)), summed over the latent, mean over the batch."""
    return (-0.5 * (1 + logvar - mu ** 2 - logvar.exp()).sum(1)).mean()


def train_length(work, data, steps, batch, seed, kl_weight=1e-3, lr=1e-3):
    torch.manual_seed(seed)
    model = LengthCVAE(cond_dim=data.c_text.shape[1])
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr)

    def step_fn(step, rng, gen):
        idx = torch.from_numpy(rng.choice(data.n, batch))
        x = (data.length[idx].float() / 150.0)[:, None]
        cond = data.c_text[idx]
        mu, logvar = torch.chunk(model.encoder(torch.cat([x, cond], 1)), 2, dim=1)
        z = mu + torch.randn(mu.shape, generator=gen) * torch.exp(0.5 * logvar)
        y = model.decoder(torch.cat([z, cond], 1))
        mse, kl = F.mse_loss(y, x), kl_divergence(mu, logvar)
        frames = (y.detach() - x).abs().mean() * 150
        return {"loss": mse + kl_weight * kl, "mse": mse, "kl": kl, "frame_error": frames}

    record = loop.run(work, "seq_cvae", model, optimizer, steps, step_fn, seed,
                      schedule=loop.cosine(steps), recipe=f"MSE + {kl_weight:g} KL, batch {batch}")
    return model, record


def dice_loss(p, y, eps=1.0):
    inter = (p * y).sum(1)
    return (1 - (2 * inter + eps) / (p.sum(1) + y.sum(1) + eps)).mean()


def train_contact(work, data, steps, batch, seed, points_per_step=256, kl_weight=1e-3, lr=5e-4):
    torch.manual_seed(seed)
    pointfeat = PointNetFeat()
    contact = ContactCVAE(cond_dim=1 + 1088 + data.c_text.shape[1])
    model = torch.nn.ModuleDict({"pointfeat": pointfeat, "contact": contact})
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr)
    table = data.objects

    def step_fn(step, rng, gen):
        idx = torch.from_numpy(rng.choice(data.n, batch))
        obj = data.obj[idx]
        unique, inverse = torch.unique(obj, return_inverse=True)
        feats = pointfeat(table.normalized[unique])[inverse]            # [B, N, 1088]
        target = data.contact[idx]                                      # [B, N]
        x_map = torch.cat([table.normalized[obj], target[..., None]], 2)
        mu, logvar = torch.chunk(contact.encoder(x_map), 2, dim=1)
        z = mu + torch.randn(mu.shape, generator=gen) * torch.exp(0.5 * logvar)
        sel = torch.randperm(feats.shape[1], generator=gen)[:points_per_step]
        cond = ContactCVAE.contact_condition(table.scale[obj], feats[:, sel], data.c_text[idx])
        zz = z[:, None].expand(-1, len(sel), -1)
        p = contact.decoder(torch.cat([zz, cond], 2))[..., 0]
        y = target[:, sel]
        bce, dice, kl = F.binary_cross_entropy(p, y), dice_loss(p, y), kl_divergence(mu, logvar)
        acc = ((p.detach() > 0.5).float() == y).float().mean()
        return {"loss": bce + dice + kl_weight * kl, "bce": bce, "dice": dice, "kl": kl, "accuracy": acc}

    record = loop.run(work, "contact", model, optimizer, steps, step_fn, seed, schedule=loop.cosine(steps),
                      log_every=20, recipe=f"BCE + Dice + {kl_weight:g} KL, batch {batch}, {points_per_step} points")
    return pointfeat, contact, record
