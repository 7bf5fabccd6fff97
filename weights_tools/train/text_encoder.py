"""Stage 1: the text encoder — CLIP's text tower architecture on our own BPE vocabulary.

CLIP was trained against images; ours is trained against what the rest of the pipeline
reads from its feature c_text:

* hand type and object by cosine similarity with the lookup prompts the library encodes
  ("A photo of right hand" ..., "A photo of {catalogue name}", include/text2hoi/lookup.hpp):
  softmax cross-entropy over those similarities (a learned temperature), with the
  prompts encoded by the same network in the same step;
* the verb and, for "pass", the direction the text names (left-to-right, right-to-left or
  unnamed): linear heads on c_text, dropped after training, so c_text carries what the
  motion depends on.

Prompts are drawn from the generator's training templates for every catalogue category
(the held-out category "can" included: the catalogue ships it, and lookup must know its
name; its motions stay held out of the motion stages). Tokens are cut after the longest
end-of-text of the batch: with CLIP's causal mask the feature at end-of-text does not see
later positions, so the cut is exact.
"""

import numpy as np
import torch
import torch.nn.functional as F

from reference.clip_text import CLIPTextTower
from reference.pipeline import HAND_PROMPTS, HAND_TYPES
from synth import interactions, objects, text as textlib

from . import loop

__all__ = ["OBJECT_PROMPT", "DIRECTIONS", "draw_prompts", "build", "train", "encode"]

OBJECT_PROMPT = "A photo of {}"
DIRECTIONS = ("unnamed", "right_first", "left_first")
VERBS = tuple(interactions.VERBS)


def direction(prompt):
    p = prompt.lower()
    if "from the right hand" in p:
        return 1
    if "from the left hand" in p:
        return 2
    return 0


def draw_prompts(rng, count, catalogue):
    """``count`` training-template prompts with labels (hand type, catalogue index, verb, direction)."""
    out = []
    for _ in range(count):
        k = int(rng.integers(len(catalogue)))
        category = catalogue[k][1]
        verbs = objects.CATALOGUE[category].verbs
        verb = verbs[int(rng.integers(len(verbs)))]
        types = interactions.VERBS[verb].hand_types
        hand = types[int(rng.integers(len(types)))]
        names = objects.CATALOGUE[category].synonyms
        name = names[int(rng.integers(len(names)))]
        first = "right" if rng.random() < 0.5 else "left"
        prompt, _ = textlib.prompt(rng, verb, hand, name, "train", first)
        out.append((prompt, HAND_TYPES.index(hand), k, VERBS.index(verb), direction(prompt)))
    return out


class Heads(torch.nn.Module):
    """The training-only parts: temperature and the verb / direction heads."""

    def __init__(self, dim):
        super().__init__()
        self.log_scale = torch.nn.Parameter(torch.tensor(np.log(10.0), dtype=torch.float32))
        self.verb = torch.nn.Linear(dim, len(VERBS))
        self.direction = torch.nn.Linear(dim, len(DIRECTIONS))


def build(vocab_size, width, layers, embed_dim):
    torch.manual_seed(0)
    return CLIPTextTower(vocab_size=vocab_size, context_length=77, width=width, layers=layers, heads=max(1, width // 64),
                         embed_dim=embed_dim)


def _tokens(tokenizer, texts, token_context=22):
    ids = torch.tensor([tokenizer.tokenize(t, token_context) for t in texts])
    cut = int(ids.argmax(dim=1).max()) + 1  # the longest end-of-text
    return ids[:, :cut]


def encode(clip, tokenizer, texts, batch=512):
    """c_text [len(texts), embed_dim] (no grad), in the release's token layout."""
    out = []
    with torch.no_grad():
        for i in range(0, len(texts), batch):
            out.append(clip.encode_text(_tokens(tokenizer, texts[i:i + batch])))
    return torch.cat(out)


def train(work, clip, tokenizer, catalogue, steps, batch, seed, lr=5e-4):
    """catalogue: [(name, category)] in the file's order."""
    heads = Heads(clip.text_projection.shape[1])
    model = torch.nn.ModuleDict({"clip": clip, "heads": heads})
    bank_texts = list(HAND_PROMPTS) + [OBJECT_PROMPT.format(name) for name, _ in catalogue]
    bank_tokens = _tokens(tokenizer, bank_texts)
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=0.01)

    def step_fn(step, rng, gen):
        items = draw_prompts(rng, batch, catalogue)
        texts, hand, obj, verb, direc = zip(*items)
        tokens = _tokens(tokenizer, list(texts))
        feats = clip.encode_text(tokens)
        bank = F.normalize(clip.encode_text(bank_tokens), dim=1)
        sim = F.normalize(feats, dim=1) @ bank.t() * heads.log_scale.exp().clamp(max=100)
        l_hand = F.cross_entropy(sim[:, :3], torch.tensor(hand))
        l_obj = F.cross_entropy(sim[:, 3:], torch.tensor(obj))
        l_verb = F.cross_entropy(heads.verb(feats), torch.tensor(verb))
        l_dir = F.cross_entropy(heads.direction(feats), torch.tensor(direc))
        with torch.no_grad():
            acc = ((sim[:, :3].argmax(1) == torch.tensor(hand)).float().mean() +
                   (sim[:, 3:].argmax(1) == torch.tensor(obj)).float().mean()) / 2
        return {"loss": l_hand + l_obj + l_verb + l_dir, "hand": l_hand, "object": l_obj, "verb": l_verb,
                "direction": l_dir, "lookup_acc": acc}

    warm = max(1, steps // 20)
    record = loop.run(work, "text_encoder", model, optimizer, steps, step_fn, seed,
                      schedule=loop.cosine(steps, warm), log_every=25, recipe=f"batch {batch}")
    return record
