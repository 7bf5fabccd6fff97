"""Exporter of CLIP's text tower (stage "clip", read by include/text2hoi/clip.hpp) and of
CLIP's BPE tokenizer (read by include/text2hoi/tokenizer.hpp).

    export(writer, state_dict, prefix="clip", dtype="f32", heads=None, token_context=22)
    export_tokenizer(writer, bpe_path, n_merges=48894)
    load_state_dict(path)        # OpenAI's TorchScript archive (ViT-B-32.pt) or a plain state_dict

``state_dict`` is a full CLIP state_dict (e.g. ``torch.jit.load("ViT-B-32.pt").state_dict()``,
whose tensors are float16) or its text part alone. Only the text tower is kept: every
``visual.*`` key, ``logit_scale`` and the integer entries ``input_resolution``,
``context_length``, ``vocab_size`` are dropped (the last two, when present, must agree
with the tensor shapes). Any other key outside the text tower is an error.

Tensors, as "<prefix>.<state_dict name>" (all float, in ``dtype``; "f16" keeps OpenAI's
half-precision weights exactly):

    token_embedding.weight [vocab, W]      positional_embedding [context, W]
    transformer.resblocks.<i>.attn.in_proj_weight [3W, W], .in_proj_bias [3W]
    transformer.resblocks.<i>.attn.out_proj.weight [W, W], .bias [W]
    transformer.resblocks.<i>.ln_1.{weight,bias} [W], .ln_2.{weight,bias} [W]
    transformer.resblocks.<i>.mlp.c_fc.weight [M, W], .bias [M]
    transformer.resblocks.<i>.mlp.c_proj.weight [W, M], .bias [W]
    ln_final.{weight,bias} [W]             text_projection [W, E]

Metadata, under "text2hoi.<prefix>.", all u32:

    width          W (512)     from token_embedding.weight
    layers         (12)        number of resblocks
    heads          (8)         argument; default W // 64, CLIP's own rule (build_model)
    mlp_width      M (2048)    from mlp.c_fc.weight
    context_length (77)        rows of positional_embedding
    vocab_size     (49408)     rows of token_embedding.weight
    embed_dim      E (512)     columns of text_projection
    token_context  (22)        argument: the context the release tokenizes with
                               (lib/networks/clip.py: max_text_len 20 + start + end)

Tokenizer (global keys, FORMAT.md): tokenizer.ggml.model = "clip", tokenizer.ggml.tokens
(49408 strings, id order), tokenizer.ggml.merges (48894 "a b" strings, rank order), and for
GGUF tools tokenizer.ggml.bos_token_id / eos_token_id / padding_token_id (u32: the ids of
<|startoftext|>, <|endoftext|>, and 0, which clip.tokenize pads with). The layout is
CLIP's (see reference/clip_tokenizer.py); the .txt.gz is recorded in provenance.sources.

Command line (writes a file holding the text tower and the tokenizer):

    /usr/bin/python3 weights_tools/stages/clip.py ViT-B-32.pt bpe_simple_vocab_16e6.txt.gz OUT.t2h.gguf [--dtype f16]
"""

import argparse
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from reference.clip_tokenizer import CLIP_N_MERGES, EOT, SOT, read_bpe_file  # noqa: E402
from stages import to_numpy  # noqa: E402

__all__ = ["export", "export_tokenizer", "load_state_dict"]

_DROPPED = ("logit_scale", "input_resolution", "context_length", "vocab_size")
_BLOCK = re.compile(r"transformer\.resblocks\.(\d+)\.(.+)")
_BLOCK_KEYS = ("attn.in_proj_weight", "attn.in_proj_bias", "attn.out_proj.weight", "attn.out_proj.bias",
               "ln_1.weight", "ln_1.bias", "mlp.c_fc.weight", "mlp.c_fc.bias", "mlp.c_proj.weight",
               "mlp.c_proj.bias", "ln_2.weight", "ln_2.bias")
_TOP_KEYS = ("token_embedding.weight", "positional_embedding", "ln_final.weight", "ln_final.bias", "text_projection")


def load_state_dict(path):
    """The state_dict of a TorchScript archive (OpenAI's ViT-*.pt) or of a torch.save'd
    state_dict (a dict of tensors, or a dict with a "state_dict" / "model" entry)."""
    import torch
    try:
        return torch.jit.load(path, map_location="cpu").state_dict()
    except RuntimeError:
        pass  # not TorchScript
    obj = torch.load(path, map_location="cpu")
    for key in ("state_dict", "model"):
        if isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: neither a TorchScript archive nor a state_dict")
    return obj


def _text_tower(state_dict):
    """The text tower's arrays and sizes; ValueError naming what is wrong."""
    sd = {}
    for k, v in state_dict.items():
        if k.startswith("visual.") or k in _DROPPED:
            continue
        if not (k in _TOP_KEYS or _BLOCK.fullmatch(k)):
            raise ValueError(f"clip state_dict: unexpected tensor {k!r}")
        sd[k] = to_numpy(v)
    for k in _TOP_KEYS:
        if k not in sd:
            raise ValueError(f"clip state_dict: tensor {k!r} is missing")
    vocab, width = sd["token_embedding.weight"].shape
    context = sd["positional_embedding"].shape[0]
    embed = sd["text_projection"].shape[1]
    blocks = sorted({int(_BLOCK.fullmatch(k).group(1)) for k in sd if k.startswith("transformer.")})
    layers = len(blocks)
    if layers == 0 or blocks != list(range(layers)):
        raise ValueError(f"clip state_dict: resblocks {blocks} are not 0..n-1")
    mlp = sd.get("transformer.resblocks.0.mlp.c_fc.weight", np.zeros((0, 0))).shape[0]
    expected = {"positional_embedding": (context, width), "text_projection": (width, embed),
                "ln_final.weight": (width,), "ln_final.bias": (width,)}
    block_shapes = {"attn.in_proj_weight": (3 * width, width), "attn.in_proj_bias": (3 * width,),
                    "attn.out_proj.weight": (width, width), "attn.out_proj.bias": (width,),
                    "ln_1.weight": (width,), "ln_1.bias": (width,), "ln_2.weight": (width,), "ln_2.bias": (width,),
                    "mlp.c_fc.weight": (mlp, width), "mlp.c_fc.bias": (mlp,),
                    "mlp.c_proj.weight": (width, mlp), "mlp.c_proj.bias": (width,)}
    for i in range(layers):
        for k in _BLOCK_KEYS:
            expected[f"transformer.resblocks.{i}.{k}"] = block_shapes[k]
    for k, want in expected.items():
        if k not in sd:
            raise ValueError(f"clip state_dict: tensor {k!r} is missing")
        if tuple(sd[k].shape) != want:
            raise ValueError(f"clip state_dict: {k} is {list(sd[k].shape)}, expected {list(want)}")
    for k, have in (("context_length", context), ("vocab_size", vocab)):
        if k in state_dict and int(to_numpy(state_dict[k])) != have:
            raise ValueError(f"clip state_dict: {k} = {int(to_numpy(state_dict[k]))} disagrees with the tensors ({have})")
    return sd, dict(width=width, layers=layers, mlp_width=mlp, context_length=context, vocab_size=vocab, embed_dim=embed)


def export(writer, state_dict, prefix="clip", dtype="f32", heads=None, token_context=22):
    """Add the text tower's tensors and hyper-parameters to ``writer`` (a t2h_gguf.Writer)."""
    sd, sizes = _text_tower(state_dict)
    sizes["heads"] = sizes["width"] // 64 if heads is None else int(heads)
    sizes["token_context"] = int(token_context)
    if sizes["heads"] < 1 or sizes["width"] % sizes["heads"]:
        raise ValueError(f"clip: width {sizes['width']} is not divisible into {sizes['heads']} heads")
    if not 2 <= sizes["token_context"] <= sizes["context_length"]:
        raise ValueError(f"clip: token_context {token_context} is outside 2..{sizes['context_length']}")
    for name, array in sd.items():
        writer.add_tensor(f"{prefix}.{name}", array.astype(np.float32), dtype)
    for key, value in sizes.items():
        writer.add_u32(f"text2hoi.{prefix}.{key}", int(value))
    return sizes


def export_tokenizer(writer, bpe_path, n_merges=CLIP_N_MERGES):
    """Add CLIP's vocabulary and merges, read from a bpe_simple_vocab_16e6.txt.gz-format file
    (n_merges None: every merge line, for a vocabulary of our own)."""
    tokens, merges = read_bpe_file(bpe_path, n_merges)
    writer.add_string("tokenizer.ggml.model", "clip")
    writer.add_strings("tokenizer.ggml.tokens", tokens)
    writer.add_strings("tokenizer.ggml.merges", merges)
    ids = {t: i for i, t in enumerate(tokens)}
    writer.add_u32("tokenizer.ggml.bos_token_id", ids[SOT])
    writer.add_u32("tokenizer.ggml.eos_token_id", ids[EOT])
    writer.add_u32("tokenizer.ggml.padding_token_id", 0)
    writer.add_source(bpe_path)
    return tokens, merges


def main(argv=None):
    import t2h_gguf
    p = argparse.ArgumentParser(description="Export CLIP's text tower and tokenizer to a text2hoi weight file.")
    p.add_argument("clip", help="ViT-B-32.pt (TorchScript) or a state_dict file")
    p.add_argument("vocab", help="bpe_simple_vocab_16e6.txt.gz")
    p.add_argument("out")
    p.add_argument("--dtype", default="f16", choices=["f32", "f16"])
    args = p.parse_args(argv)
    w = t2h_gguf.Writer(model_kind="clip", name="CLIP text tower", tool="weights_tools/stages/clip.py")
    export(w, load_state_dict(args.clip), dtype=args.dtype)
    export_tokenizer(w, args.vocab)
    w.add_source(args.clip)
    w.set_command(" ".join(sys.argv))
    w.write(args.out)


if __name__ == "__main__":
    main()
