"""Text-only metrics (no diffusion): hand type, object lookup and motion length from a prompt.

    stages = load_text_stages(t2h_gguf.read("model.t2h.gguf"))
    hand_type, name, frames = predict(stages, "Pick up the mug with your right hand.", seed=7)
    category_of("coffee mug")   # -> "mug"

The weight file's tokenizer, text tower and length decoder, loaded into the reference
modules (``reference/``: the parity references of the C++ stages, equal to them within
float rounding), and run as ``reference/pipeline.py`` runs them: ``encode_text``,
``choose_hand_type``, the length latent of ``rng.py`` for the seed, L = (max_frames * y)
truncated and clamped to 1 .. max_frames. The object is the catalogue name whose prompt
"A photo of {name}" is most similar (include/text2hoi/lookup.hpp). This is the exact
computation of ``text2hoi generate`` for the same prompt and seed, at the cost of the
text encoder alone; the evaluation checks it against the CLI's JSON for the items it runs.
"""

import types

import torch

import t2h_gguf
from reference import load, pipeline, rng
from synth import objects

__all__ = ["load_text_stages", "predict", "category_of"]


def load_text_stages(f):
    """Tokenizer, CLIP text tower, length CVAE and object catalogue of a weight file read by
    t2h_gguf.read (a namespace that reference.pipeline's text functions accept as their
    Models), with the catalogue's prompt features ``object_bank`` (L2-normalised, [names, D];
    None without one)."""
    meta = lambda key: f.value(f"text2hoi.{key}")  # noqa: E731
    stages = types.SimpleNamespace(
        tokenizer=load.tokenizer(f), clip=load.clip_tower(f), seq_cvae=load.length_cvae(f),
        token_context=meta("clip.token_context"), max_frames=meta("seq_cvae.max_frames"),
        object_names=list(f.value("text2hoi.objects.names")) if "text2hoi.objects.names" in f.metadata else [],
        object_bank=None)
    if stages.object_names:
        with torch.no_grad():
            bank = torch.cat([pipeline.encode_text(stages, f"A photo of {n}") for n in stages.object_names])
        stages.object_bank = torch.nn.functional.normalize(bank, dim=1)
    return stages


@torch.no_grad()
def predict(stages, text, seed):
    """(hand type, catalogue name or None, frames) that ``text2hoi generate`` picks for
    ``text`` with ``--seed seed``."""
    c_text = pipeline.encode_text(stages, text)
    hand_type = pipeline.choose_hand_type(stages, c_text)
    name = None
    if stages.object_bank is not None:
        sim = torch.cosine_similarity(torch.nn.functional.normalize(c_text, dim=1), stages.object_bank)
        name = stages.object_names[int(sim.argmax())]
    z = torch.from_numpy(rng.normal(seed, rng.LENGTH_LATENT, 0, stages.seq_cvae.latent_dim))[None]
    frames = int((stages.seq_cvae.decode(c_text, z) * stages.max_frames).long())
    return hand_type, name, min(max(frames, 1), stages.max_frames)


def category_of(name):
    """The category a catalogue name stands for: a category, one of its synonyms, or an
    instance name "<category>_<size>"; None for any other name."""
    for category, entry in objects.CATALOGUE.items():
        if name == category or name in entry.synonyms:
            return category
    stem, _, size = name.rpartition("_")
    return stem if stem in objects.CATALOGUE and size.isdigit() else None
