"""The motion classifier of the evaluation and the distribution metrics on its features.

    model, path = load_or_train("DIR/train.npz", hands, hand.hand_digest(weights), "/tmp/t2h_eval")
    emb, verb_logits, hand_logits = embed(model, [features(seq, hands), ...])
    frechet_distance(emb_generated, emb_real); diversity(emb, rng); multimodality([emb_of_one_prompt, ...])

As in Text2HOI's evaluation (IMOS / T2M recipe): a GRU over per-frame features, trained on
the training split (its first SETTINGS["sequences"]) to recognise the verb and the hand
type; its penultimate layer is the feature space of FID, diversity and multimodality.
Per-frame features: the 21 joints of each hand minus the object's translation (zeros for
an absent hand) and the object pose [t | rot6d | lid angle] (direct form), normalised by
the training frames' mean and spread; the GRU reads every second frame (15 fps).
Training takes a few minutes on one CPU thread; the model is cached in a file keyed by
the training split's bytes, the hand layer and the settings below.

Metrics (T2M's definitions, sample sizes scaled to what an evaluation has):
* accuracy top-k: the item's verb among the k largest verb logits;
* FID: Frechet distance of Gaussians fitted to two feature sets;
* diversity: mean distance of DIVERSITY_PAIRS random pairs (all pairs when fewer exist);
* multimodality: mean distance between the pairs of generations of one prompt, averaged
  over prompts.
"""

import hashlib
import json
import os

import numpy as np
import torch
from torch import nn

from synth import dataset, hand as handlib, interactions

from . import motion

__all__ = ["FEATURES", "features", "MotionClassifier", "train", "split_features", "load_or_train", "embed",
           "top_k_accuracy", "frechet_distance", "diversity", "multimodality", "DIVERSITY_PAIRS"]

FEATURES = 2 * 63 + 10
SETTINGS = dict(version=1, stride=2, hidden=128, embed=32, epochs=8, batch=64, lr=2e-3, seed=0, sequences=3000)
DIVERSITY_PAIRS = 300
VERBS = dataset.VERB_ORDER
HAND_TYPES = interactions.HAND_TYPES


def features(seq, hands):
    """[L, FEATURES] float32 per-frame features of a Sequence (module docstring)."""
    out = np.zeros((seq.length, FEATURES), dtype=np.float32)
    for k, side in enumerate(("left", "right")):
        if side in seq.rot:
            _, joints = hands[side].forward(seq.rot[side], seq.wrist[side], vertices=np.zeros(0, dtype=np.int64))
            out[:, 63 * k:63 * (k + 1)] = (joints - seq.obj_t[:, None]).reshape(seq.length, 63)
    out[:, 126:129] = seq.obj_t
    out[:, 129:135] = handlib.rotmat_to_rot6d(seq.obj_rot).reshape(seq.length, 6)
    out[:, 135] = seq.angle
    return out


class MotionClassifier(nn.Module):
    """GRU over every ``stride``-th normalised frame -> last valid state -> embedding (ReLU)
    -> verb / hand-type logits."""

    def __init__(self, stride, hidden, embed):
        super().__init__()
        self.stride = stride
        self.register_buffer("mean", torch.zeros(FEATURES))
        self.register_buffer("scale", torch.ones(FEATURES))
        self.gru = nn.GRU(FEATURES, hidden, batch_first=True)
        self.embedding = nn.Sequential(nn.Linear(hidden, embed), nn.ReLU())
        self.verb = nn.Linear(embed, len(VERBS))
        self.hand_type = nn.Linear(embed, len(HAND_TYPES))

    def forward(self, x, lengths):
        """x [B, T, FEATURES] zero padded, lengths [B] -> (embedding [B, E], verb logits, hand-type logits)."""
        x = (x[:, ::self.stride] - self.mean) / self.scale
        lengths = (lengths + self.stride - 1) // self.stride
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
        _, h = self.gru(packed)
        e = self.embedding(h[-1])
        return e, self.verb(e), self.hand_type(e)


def _batch(feats):
    lengths = torch.tensor([len(f) for f in feats])
    x = torch.zeros(len(feats), int(lengths.max()), FEATURES)
    for k, f in enumerate(feats):
        x[k, :len(f)] = torch.from_numpy(f)
    return x, lengths


def train(feats, verbs, hand_types, settings=SETTINGS, log=None):
    """A classifier trained on features [L_i, FEATURES] with verb / hand-type indices."""
    torch.manual_seed(settings["seed"])
    rng = np.random.default_rng(settings["seed"])
    model = MotionClassifier(settings["stride"], settings["hidden"], settings["embed"])
    frames = np.concatenate(feats)
    model.mean.copy_(torch.from_numpy(frames.mean(0)))
    model.scale.copy_(torch.from_numpy(np.maximum(frames.std(0), 1e-3)))
    verbs, hand_types = torch.as_tensor(verbs), torch.as_tensor(hand_types)
    opt = torch.optim.Adam(model.parameters(), lr=settings["lr"])
    steps = settings["epochs"] * -(-len(feats) // settings["batch"])
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, settings["lr"], total_steps=steps)
    for epoch in range(settings["epochs"]):
        order, total = rng.permutation(len(feats)), 0.0
        for s in range(0, len(order), settings["batch"]):
            idx = order[s:s + settings["batch"]]
            _, v, h = model(*_batch([feats[i] for i in idx]))
            loss = nn.functional.cross_entropy(v, verbs[idx]) + nn.functional.cross_entropy(h, hand_types[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss) * len(idx)
        if log:
            log(f"classifier epoch {epoch + 1}/{settings['epochs']}: loss {total / len(feats):.3f}")
    return model.eval()


def split_features(data, hands, count=None):
    """Features and (verb, hand-type) indices of the first ``count`` (default all) sequences of a loaded split."""
    n = len(data) if count is None else min(count, len(data))
    feats = [features(motion.from_dataset(data, i, hands), hands) for i in range(n)]
    verbs = [VERBS.index(str(v)) for v in data.a["verb"][:n]]
    types = [HAND_TYPES.index(str(h)) for h in data.a["hand_type"][:n]]
    return feats, verbs, types


def load_or_train(train_path, hands, hand_digest, cache_dir, settings=SETTINGS, log=None):
    """The classifier for a training split: from ``cache_dir`` when trained before (same
    split bytes, hand layer and settings), else trained now and stored there."""
    key = hashlib.sha256()
    with open(train_path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            key.update(block)
    key.update(hand_digest.encode())
    key.update(json.dumps(settings, sort_keys=True).encode())
    path = os.path.join(cache_dir, f"motion_classifier-{key.hexdigest()[:16]}.pt")
    model = MotionClassifier(settings["stride"], settings["hidden"], settings["embed"])
    if os.path.exists(path):
        model.load_state_dict(torch.load(path))
        return model.eval(), path
    feats, verbs, types = split_features(dataset.load(train_path), hands, settings["sequences"])
    model = train(feats, verbs, types, settings, log)
    os.makedirs(cache_dir, exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    torch.save(model.state_dict(), tmp)
    os.replace(tmp, path)
    return model, path


@torch.no_grad()
def embed(model, feats, batch=256):
    """(embeddings [N, E], verb logits [N, verbs], hand-type logits [N, 3]) as numpy."""
    parts = [model(*_batch(feats[s:s + batch])) for s in range(0, len(feats), batch)]
    return tuple(torch.cat([p[k] for p in parts]).numpy() for k in range(3))


def top_k_accuracy(logits, labels, k):
    top = np.argsort(-logits, axis=1)[:, :k]
    return float((top == np.asarray(labels)[:, None]).any(1).mean())


def frechet_distance(a, b):
    """|mu_a - mu_b|^2 + tr(S_a + S_b - 2 (S_a^1/2 S_b S_a^1/2)^1/2) of features [N, E]."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    sa, sb = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    w, v = np.linalg.eigh(sa)
    root = (v * np.sqrt(np.maximum(w, 0))) @ v.T
    cross = np.sqrt(np.maximum(np.linalg.eigvalsh(root @ sb @ root), 0)).sum()
    return float(((a.mean(0) - b.mean(0)) ** 2).sum() + np.trace(sa) + np.trace(sb) - 2 * cross)


def diversity(emb, rng, pairs=DIVERSITY_PAIRS):
    """Mean distance of ``pairs`` distinct random pairs of rows (all pairs when fewer exist)."""
    n = len(emb)
    i, j = np.triu_indices(n, 1)
    if len(i) > pairs:
        pick = rng.choice(len(i), pairs, replace=False)
        i, j = i[pick], j[pick]
    return float(np.linalg.norm(emb[i] - emb[j], axis=1).mean()) if len(i) else float("nan")


def multimodality(groups):
    """Mean over groups (generations of one prompt, [M, E] each) of their mean pairwise distance."""
    per = [np.linalg.norm(g[i] - g[j], axis=1).mean() for g in groups if len(g) > 1
           for i, j in [np.triu_indices(len(g), 1)]]
    return float(np.mean(per)) if per else float("nan")
