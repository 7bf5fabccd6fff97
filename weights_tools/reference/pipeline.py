"""The whole Text2HOI generation in PyTorch, on our reference modules, with the seeded
noise of rng.py: what include/text2hoi/pipeline.hpp computes, written independently,
so that the two can be compared end to end on the same weights and the same noise.

The order is the release's demo (RELEASE_NOTES.md section 11), for one sample:
text -> tokens (22 zero-padded to 77) -> CLIP feature -> hand type (unless given) ->
length L (unless given) -> object points (FPS) -> PointNet -> contact map -> object
condition F -> DDPM sampling over all max_frames frames with the release's masks ->
MANO joints of the coarse hands -> posed object points -> refiner -> MANO of the
refined hands. Random draws, all from rng.py with the given seed:

    length latent   LENGTH_LATENT  numbers 0 .. latent-1
    contact latent  CONTACT_LATENT numbers 0 .. latent-1
    x_T[offset]     INITIAL_MOTION number offset          (offset in the motion layout:
    eps_t[offset]   STEP_NOISE     number t*N + offset     [left | right | object], each
                                                           max_frames x features, N total)
"""

from dataclasses import dataclass, field

import numpy as np
import torch

from . import geometry, rng
from .diffusion import Schedule, texthom_denoiser
from .refiner import assemble_refiner_input, transform_object_points

HAND_PROMPTS = ("A photo of right hand", "A photo of left hand", "A photo of both hands")
HAND_TYPES = ("right", "left", "both")


@dataclass
class Models:
    """The reference modules of one model (eval mode, float32) and its conventions."""
    tokenizer: object        # clip_tokenizer.ClipTokenizer
    clip: torch.nn.Module    # clip_text.CLIPTextTower
    seq_cvae: torch.nn.Module
    pointfeat: torch.nn.Module
    contact: torch.nn.Module
    texthom: torch.nn.Module
    refiner: torch.nn.Module
    mano: dict               # "right" / "left" -> mano.ManoLayer
    dataset: str             # "grab" | "h2o" | "arctic": object posing convention
    schedule: Schedule = field(default_factory=Schedule)
    token_context: int = 22
    max_frames: int = 150
    points: int = 1024


def encode_text(m, text):
    ids = m.tokenizer.release_layout(text, m.token_context, m.clip.context_length)
    return m.clip.encode_text(torch.tensor([ids]))  # [1, 512]


def choose_hand_type(m, c_text):
    bank = torch.cat([encode_text(m, p) for p in HAND_PROMPTS])
    sim = torch.cosine_similarity(torch.nn.functional.normalize(c_text, dim=1),
                                  torch.nn.functional.normalize(bank, dim=1))
    return HAND_TYPES[int(sim.argmax())]


def motion_noise(seed, stream, first, sizes):
    """Tensors [1, max_frames, features] for left, right, object from one stream slice."""
    out, offset = [], first
    for frames, features in sizes:
        out.append(torch.from_numpy(rng.normal(seed, stream, offset, frames * features)).reshape(1, frames, features))
        offset += frames * features
    return out


@torch.no_grad()
def object_condition(m, vertices, triangles, seed, c_text, vertex_top=None):
    """Points, PointNet features and the contact CVAE's input for one object.

    Returns (points [N, 3], top labels or None, scale, centroid [3], point features
    [1, N, 1088], contact condition [1, N, 1 + 1088 + text])."""
    points, _, top = geometry.sample_object_points(vertices, triangles, m.points, seed, vertex_top)
    p_norm, centroid, scale = geometry.normalize(points)
    point_feat = m.pointfeat(torch.from_numpy(p_norm)[None])  # [1, N, global | local]
    cond = m.contact.contact_condition(torch.tensor([float(scale)]), point_feat, c_text)
    return points, top, scale, centroid, point_feat, cond


@torch.no_grad()
def generate(m, text, vertices, triangles, seed, hand_type=None, frames=None, vertex_top=None, steps=0, method="ddpm",
             eta=0.0, guidance=1.0):
    """One generation. Returns a dict of numpy arrays and values (see the keys below).
    steps / method / eta: the sampler (0 = all the schedule's steps; "ddpm" or "ddim").
    guidance: classifier-free guidance scale (texthom_denoiser); 1 = none."""
    c_text = encode_text(m, text)
    hand_type = hand_type or choose_hand_type(m, c_text)

    if frames is None:
        z = torch.from_numpy(rng.normal(seed, rng.LENGTH_LATENT, 0, m.seq_cvae.latent_dim))[None]
        frames = int((m.seq_cvae.decode(c_text, z) * m.max_frames).long())
    frames = min(max(frames, 1), m.max_frames)  # the release would give NaN for 0

    points, top, scale, centroid, point_feat, cond = object_condition(m, vertices, triangles, seed, c_text, vertex_top)
    global_feat = point_feat[0, 0, :m.pointfeat.global_dim]
    zc = torch.from_numpy(rng.normal(seed, rng.CONTACT_LATENT, 0, m.contact.latent_dim))[None]
    probability = m.contact.decode(cond, zc)[0, :, 0]
    contact = (probability > 0.5).float()
    obj_feat = torch.cat([global_feat, contact, torch.tensor([float(scale)]), torch.from_numpy(centroid)])[None]

    # Diffusion over every frame with the release's masks.
    hand_features = m.texthom.hand_nfeats
    object_features = m.texthom.obj_nfeats
    sizes = [(m.max_frames, hand_features)] * 2 + [(m.max_frames, object_features)]
    total = sum(f * c for f, c in sizes)
    valid = torch.arange(m.max_frames)[None] < frames
    none = torch.zeros_like(valid)
    left_valid = valid if hand_type in ("left", "both") else none
    right_valid = valid if hand_type in ("right", "both") else none

    denoise = texthom_denoiser(m.texthom, obj_feat, c_text, left_valid, right_valid, valid, guidance)

    x_T = motion_noise(seed, rng.INITIAL_MOTION, 0, sizes)
    schedule = m.schedule.respaced(steps or m.schedule.T)
    xl, xr, xo = schedule.sample(denoise, x_T, lambda t: motion_noise(seed, rng.STEP_NOISE, t * total, sizes),
                                 method=method, eta=eta)

    # Coarse hands -> joints; posed object points; refiner; final hands.
    present = [s for s, v in (("left", left_valid), ("right", right_valid)) if bool(v.any())]
    coarse = {"left": xl[0, :frames], "right": xr[0, :frames]}
    x_obj = xo[:, :frames]
    obj_pc = torch.from_numpy(points)[None]
    top_mask = None if top is None else torch.from_numpy(top.astype(np.float32))[None]
    posed = transform_object_points(x_obj, obj_pc, m.dataset, top_mask)  # [1, L, N, 3]
    inputs = {}
    for side in present:
        _, joints = m.mano[side].forward_network(coarse[side])
        inputs[side] = assemble_refiner_input(coarse[side][None], joints[None], posed, contact[None])
    pad = torch.zeros(1, m.max_frames, inputs[present[0]].shape[-1])

    def padded(side):
        x = pad.clone()
        if side in inputs:
            x[:, :frames] = inputs[side]
        return x

    refined_l, refined_r = m.refiner(padded("left"), padded("right"), left_valid, right_valid)
    refined = {"left": refined_l[0, :frames], "right": refined_r[0, :frames]}

    out = dict(hand_type=hand_type, frames=frames, contact=contact.numpy(), contact_probability=probability.numpy(),
               points=points, object=x_obj[0].numpy(), posed_points=posed[0].numpy(), text_feature=c_text[0].numpy())
    for side in present:
        verts, joints = m.mano[side].forward_network(refined[side])
        out[f"{side}_coarse"] = coarse[side].numpy()
        out[f"{side}_refined"] = refined[side].numpy()
        out[f"{side}_vertices"] = verts.numpy()
        out[f"{side}_joints"] = joints.numpy()
    return out
