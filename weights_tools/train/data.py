"""The generated dataset as training tensors, and length-bucketed batches.

    data = MotionData(dataset.load("train.npz"), c_text, object_features)
    b = data.batch(rng, 32)     # dict of tensors cut to the longest sequence of the batch
    b = data.batch(rng, 16, among=indices)   # drawn from those sequences only

Every sequence is stored padded to max_frames (float32); a batch draws sequences of
similar length (a random window of the length-sorted order), so padding — which the
networks mask out and the losses ignore — costs little.
"""

import numpy as np
import torch

from reference import geometry

__all__ = ["ObjectTable", "MotionData"]


class ObjectTable:
    """Per object instance of the dataset: canonical points, top labels, normals at the
    points, and the normalisation (centroid, scale) the pipeline computes."""

    def __init__(self, arrays):
        a = arrays
        self.points = torch.from_numpy(a["obj_points"].astype(np.float32))        # [K, N, 3]
        self.top = torch.from_numpy(a["obj_point_top"].astype(np.float32))        # [K, N]
        vertex = a["obj_vertex_start"][:-1, None] + a["obj_point_vertex"]
        self.normals = torch.from_numpy(a["obj_normals"][vertex].astype(np.float32))
        norm = [geometry.normalize(p) for p in a["obj_points"].astype(np.float32)]
        self.normalized = torch.from_numpy(np.stack([n[0] for n in norm]).astype(np.float32))
        self.centroid = torch.from_numpy(np.stack([n[1] for n in norm]).astype(np.float32))
        self.scale = torch.tensor([float(n[2]) for n in norm], dtype=torch.float32)
        self.names = [str(s) for s in a["obj_name"]]
        self.categories = [str(s) for s in a["obj_category"]]
        self.sizes = [int(s) for s in a["obj_size"]]


class MotionData:
    def __init__(self, ds, c_text, max_frames=150):
        a = ds.a
        n = len(ds)
        self.n = n
        self.length = torch.from_numpy(a["length"].astype(np.int64))
        self.is_l = torch.from_numpy(a["is_lhand"].astype(bool))
        self.is_r = torch.from_numpy(a["is_rhand"].astype(bool))
        self.obj = torch.from_numpy(a["object_index"].astype(np.int64))
        self.c_text = c_text
        self.contact = torch.from_numpy(np.stack([ds.contact(i) for i in range(n)]).astype(np.float32))
        self.x = {k: torch.zeros(n, max_frames, w) for k, w in (("x_lhand", 99), ("x_rhand", 99), ("x_obj", 10))}
        for i in range(n):
            for k in self.x:
                f = ds.frames(i, k)
                if f is not None:
                    self.x[k][i, :len(f)] = torch.from_numpy(f)
        self.order = np.argsort(a["length"], kind="stable")
        self.objects = ObjectTable(a)
        self.verb = [str(v) for v in a["verb"]]
        self.text = [str(t) for t in a["text"]]

    def indices(self, rng, size, among=None):
        """``size`` sequences of similar length: drawn from a window of 4 x size in length order
        (of all sequences, or of the indices ``among``)."""
        order = self.order if among is None else np.asarray(among)[np.argsort(self.length.numpy()[among],
                                                                               kind="stable")]
        window = min(len(order), 4 * size)
        start = int(rng.integers(len(order) - window + 1))
        return order[start + rng.choice(window, size=size, replace=False)]

    def batch(self, rng, size, idx=None, among=None):
        idx = torch.from_numpy(self.indices(rng, size, among) if idx is None else np.asarray(idx))
        length = self.length[idx]
        frames = int(length.max())
        valid = torch.arange(frames)[None] < length[:, None]
        obj = self.obj[idx]
        out = {k: v[idx, :frames] for k, v in self.x.items()}
        out.update(index=idx, length=length, valid=valid, valid_l=valid & self.is_l[idx, None],
                   valid_r=valid & self.is_r[idx, None], c_text=self.c_text[idx], contact=self.contact[idx], obj=obj,
                   points=self.objects.points[obj], top=self.objects.top[obj], normals=self.objects.normals[obj],
                   scale=self.objects.scale[obj], centroid=self.objects.centroid[obj])
        return out
