"""The reference modules of a text2hoi weight file: the PyTorch reference pipeline on any
file that the library reads (weights_tools/ must be on sys.path, as for every tool).

    models = load_models(t2h_gguf.read("model.t2h.gguf"))   # a pipeline.Models, eval, float32
    out = pipeline.generate(models, text, vertices, triangles, seed)

Each stage is built at the sizes of the file's metadata (weights_tools/FORMAT.md) and takes
the tensors "<prefix>.<state_dict name>" (stored float16 ones as float32) strictly: only
what the exporters leave out may be missing (the CVAEs' training-only encoders, the
refiner's unused inherited modules, the denoiser's second name of its position table).
The diffusion schedule must be the release's cosine one (s = 0.008, max_beta = 0.999),
the only one the reference Schedule builds.
"""

import numpy as np
import torch

from . import pipeline
from .clip_text import CLIPTextTower
from .clip_tokenizer import ClipTokenizer
from .cvae import ContactCVAE, LengthCVAE
from .diffusion import Schedule
from .mano import ManoLayer
from .pointnet import PointNetFeat
from .refiner import Refiner
from .texthom import TextHOM

__all__ = ["load_state", "clip_tower", "length_cvae", "tokenizer", "mano_model", "load_models"]

# object_rotation, articulated -> the posing convention of pipeline.Models.dataset
_DATASETS = {("transpose", False): "grab", ("direct", False): "h2o", ("direct", True): "arctic"}


def load_state(module, file, prefix, optional=()):
    """The tensors "<prefix>.*" of ``file`` into ``module`` (returned in eval mode); only
    names starting with one of ``optional`` (and BatchNorm's num_batches_tracked, which no
    file stores) may be missing."""
    state = {n[len(prefix) + 1:]: torch.from_numpy(np.asarray(file.tensor(n), dtype=np.float32))
             for n in file.tensors if n.startswith(prefix + ".")}
    missing, unexpected = module.load_state_dict(state, strict=False)
    missing = [k for k in missing if not k.startswith(tuple(optional)) and not k.endswith("num_batches_tracked")]
    if missing or unexpected:
        raise ValueError(f"{prefix}: tensors missing {missing[:4]}, unexpected {unexpected[:4]}")
    return module.eval()


def _meta(file, key):
    return file.value(f"text2hoi.{key}")


def clip_tower(file):
    width = _meta(file, "clip.width")
    if _meta(file, "clip.mlp_width") != 4 * width:
        raise ValueError(f"clip: mlp_width {_meta(file, 'clip.mlp_width')} is not 4 x width (the reference tower's)")
    tower = CLIPTextTower(vocab_size=_meta(file, "clip.vocab_size"), context_length=_meta(file, "clip.context_length"),
                          width=width, layers=_meta(file, "clip.layers"), heads=_meta(file, "clip.heads"),
                          embed_dim=_meta(file, "clip.embed_dim"))
    return load_state(tower, file, "clip")


def _cvae(file, cls, prefix):
    """A CVAE's decoder (its encoder, training-only, may be absent)."""
    m = lambda k: _meta(file, f"{prefix}.{k}")  # noqa: E731
    if abs(m("negative_slope") - 0.2) > 1e-7:
        raise ValueError(f"{prefix}: negative_slope {m('negative_slope')} is not the reference decoder's 0.2")
    net = cls(latent_dim=m("latent_dim"), cond_dim=m("cond_dim"), decoder_layer_dims=list(m("decoder_dims")),
              final_sigmoid=bool(m("final_sigmoid")))
    return load_state(net, file, prefix, optional=("encoder.",))


def length_cvae(file):
    return _cvae(file, LengthCVAE, "seq_cvae")


def tokenizer(file):
    return ClipTokenizer(file.value("tokenizer.ggml.tokens"), file.value("tokenizer.ggml.merges"))


def mano_model(file, side):
    """The hand layer hand.<side>.* as a MANO model dict (what ManoLayer and
    stages.hand.export take) and its tip vertices."""
    prefix = f"hand.{side}."
    get = lambda n: file.tensor(prefix + n)  # noqa: E731
    nv = get("v_template").shape[0]
    parents = get("kintree_parents").astype(np.int64)
    model = {"v_template": get("v_template"), "shapedirs": get("shapedirs"), "posedirs": get("posedirs").reshape(nv, 3, -1),
             "J_regressor": get("J_regressor"), "weights": get("weights"), "hands_mean": get("hands_mean"),
             "f": get("faces").astype(np.int64), "kintree_table": np.stack([parents, np.arange(len(parents))])}
    return model, get("tip_vertices").astype(np.int64).tolist()


def _pointfeat(file):
    dims = {k: _meta(file, f"pointfeat.{k}") for k in ("in_dim", "conv1_dim", "conv2_dim", "global_dim", "fc1_dim", "fc2_dim")}
    if abs(_meta(file, "pointfeat.bn_eps") - 1e-5) > 1e-9:
        raise ValueError("pointfeat: bn_eps is not BatchNorm1d's 1e-5 (the reference module's)")
    net = PointNetFeat(in_dim=dims["in_dim"], conv_dims=(dims["conv1_dim"], dims["conv2_dim"], dims["global_dim"]),
                       fc_dims=(dims["fc1_dim"], dims["fc2_dim"]))
    return load_state(net, file, "pointfeat")


def _texthom(file):
    m = lambda k: _meta(file, f"texthom.{k}")  # noqa: E731
    net = TextHOM(hand_nfeats=m("hand_features"), obj_nfeats=m("object_features"), latent_dim=m("d_model"), ff_size=m("ffn"),
                  num_layers=m("layers"), num_heads=m("heads"), clip_dim=m("text_features"),
                  obj_feat_dim=m("object_condition"), max_len=m("pe_rows"))
    return load_state(net, file, "texthom", optional=("embed_timestep.sequence_pos_encoder.",))


def _refiner(file):
    m = lambda k: _meta(file, f"refiner.{k}")  # noqa: E731
    net = Refiner(hand_input_nfeats=m("input_features"), hand_output_nfeats=m("hand_features"), latent_dim=m("d_model"),
                  ff_size=m("ffn"), num_layers=m("layers"), num_heads=m("heads"), max_len=m("position_rows"))
    return load_state(net, file, "refiner", optional=("init_fc_obj.", "embed_timestep.", "embed_obj.", "out_fc_obj."))


def load_models(file):
    """Every stage of a read weight file (t2h_gguf.read) as a pipeline.Models."""
    schedule = (_meta(file, "diffusion.schedule"), _meta(file, "diffusion.cosine_s"), _meta(file, "diffusion.max_beta"))
    if schedule[0] != "cosine" or abs(schedule[1] - 0.008) > 1e-12 or abs(schedule[2] - 0.999) > 1e-12:
        raise ValueError(f"diffusion: schedule {schedule} is not the release's cosine one (the reference Schedule's)")
    convention = (_meta(file, "dataset.object_rotation"), bool(_meta(file, "dataset.articulated")))
    flat = bool(_meta(file, "hand.flat_hand_mean"))
    hands = {}
    for side in ("right", "left"):
        model, tips = mano_model(file, side)
        hands[side] = ManoLayer(model, flat, tips)
    return pipeline.Models(
        tokenizer=tokenizer(file), clip=clip_tower(file), seq_cvae=length_cvae(file), pointfeat=_pointfeat(file),
        contact=_cvae(file, ContactCVAE, "contact_estimator"), texthom=_texthom(file), refiner=_refiner(file), mano=hands,
        dataset=_DATASETS[convention], schedule=Schedule(T=_meta(file, "diffusion.steps")),
        token_context=_meta(file, "clip.token_context"), max_frames=_meta(file, "texthom.max_frames"),
        points=_meta(file, "pointfeat.num_points"))
