"""Differentiable hand layer for the training losses: hand vectors -> 21 joints and vertices.

    hands = {side: TorchHand(file, side) for side in ("left", "right")}
    joints = hands["right"].joints(x)            # x [..., 99] -> [..., 21, 3]
    verts = hands["right"].vertices(x, idx)      # -> [..., len(idx), 3]

The same computation as synth/hand.py's Hand.forward (and MANO's, with zero shape): rot6d
-> matrices (reference.refiner.rot6d_to_rotmat), forward kinematics over the kinematic
tree, linear blend skinning with pose correctives, translation added last. Straight from
the matrices (no axis-angle round trip), so gradients stay finite at the identity.
"""

import numpy as np
import torch

from reference.refiner import rot6d_to_rotmat

__all__ = ["TorchHand"]


class TorchHand:
    def __init__(self, file, side):
        get = lambda n: torch.from_numpy(np.asarray(file.tensor(f"hand.{side}.{n}"), dtype=np.float32))  # noqa: E731
        if not bool(file.value("text2hoi.hand.flat_hand_mean")):
            raise ValueError("training expects a flat-hand-mean hand layer")
        self.v_template = get("v_template")
        self.weights = get("weights")
        self.posedirs = get("posedirs")  # [3V, 9(J-1)]
        self.parents = [int(p) for p in np.asarray(file.tensor(f"hand.{side}.kintree_parents"))]
        self.tips = torch.from_numpy(np.asarray(file.tensor(f"hand.{side}.tip_vertices"), dtype=np.int64))
        self.rest = get("J_regressor") @ self.v_template  # [16, 3]
        self.num_vertices = self.v_template.shape[0]

    def _transforms(self, x):
        rot = rot6d_to_rotmat(x[..., 3:].reshape(*x.shape[:-1], -1, 6))  # [..., 16, 3, 3]
        j = self.rest
        g_rot, g_t = [rot[..., 0, :, :]], [j[0].expand(*x.shape[:-1], 3)]
        for k in range(1, len(self.parents)):
            p = self.parents[k]
            g_rot.append(g_rot[p] @ rot[..., k, :, :])
            g_t.append((g_rot[p] @ (j[k] - j[p]))  + g_t[p])
        return rot, torch.stack(g_rot, -3), torch.stack(g_t, -2)

    def _skin(self, x, rot, g_rot, g_t, idx):
        v = self.v_template[idx]
        rows = (3 * idx[:, None] + torch.arange(3)).reshape(-1)
        feat = (rot[..., 1:, :, :] - torch.eye(3)).flatten(-3)
        v = v + (feat @ self.posedirs[rows].t()).reshape(*x.shape[:-1], len(idx), 3)
        trans = g_t - (g_rot @ self.rest[..., None])[..., 0]  # [..., 16, 3]
        w = self.weights[idx]  # [n, 16]
        m_rot = torch.einsum("nj,...jab->...nab", w, g_rot)
        m_t = torch.einsum("nj,...ja->...na", w, trans)
        return (m_rot @ v[..., None])[..., 0] + m_t + x[..., None, :3]

    def joints(self, x):
        rot, g_rot, g_t = self._transforms(x)
        tips = self._skin(x, rot, g_rot, g_t, self.tips)
        return torch.cat([g_t + x[..., None, :3], tips], -2)

    def vertices(self, x, idx):
        rot, g_rot, g_t = self._transforms(x)
        return self._skin(x, rot, g_rot, g_t, idx)
