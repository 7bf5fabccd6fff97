"""Reference of include/text2hoi/settle.hpp: the settling of the refined hands (not a stage
of the release; the header documents the procedure, and this follows it step by step).

    surface = Surface(vertices, triangles, vertex_top)      # the object mesh, object frame
    settled = settle_hands(surface, object_params, points, point_top, convention, layers, params)

numpy in float64 for the geometry; the hands through reference.mano's float32 layer and
the finger turns in float32, as the C++ (its hand layer and rotation.hpp are float32).
The signed distance is a brute-force nearest triangle (the C++ walks a tree to the same
triangle). Tested against the C++ by tests/unit/test_settle.cpp on the fixture of
weights_tools/tests/parity_settle.py.
"""

import dataclasses

import numpy as np
import torch

from .refiner import rot6d_to_rotmat

__all__ = ["Options", "Surface", "settle_hands"]


@dataclasses.dataclass
class Options:
    hold_speed: float = 0.03
    reach: float = 0.04
    grip_depth: float = 0.0015
    push_depth: float = 0.001
    push_slack: float = 0.0005
    smooth_frames: float = 2.0
    settle_passes: int = 3
    tip_gap: float = 0.001
    tip_reach: float = 0.02
    finger_depth: float = 0.002
    curl_min: float = -0.4
    curl_max: float = 1.4
    curl_cost: float = 0.002
    curl_levels: int = 19
    spread_above: float = 0.003
    finger_spread: float = 0.2
    thumb_turn: float = 0.3


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 0, v / np.where(n > 0, n, 1), 0)


def _nearest_on_triangles(p, a, b, c):
    """Ericson's closest point of each triangle to each point: q [P, F, 3] and the feature
    [P, F] (0 face, 1-3 vertices a b c, 4-6 edges ab bc ca), the C++'s case order."""
    p = p[:, None]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        v_ab = d1 / (d1 - d3)
        w_ac = d2 / (d2 - d6)
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1 / (va + vb + vc)
    cases = [(d1 <= 0) & (d2 <= 0), (d3 >= 0) & (d4 <= d3), (vc <= 0) & (d1 >= 0) & (d3 <= 0),
             (d6 >= 0) & (d5 <= d6), (vb <= 0) & (d2 >= 0) & (d6 <= 0), (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)]
    points = [np.broadcast_to(a, ap.shape), np.broadcast_to(b, ap.shape), a + v_ab[..., None] * ab,
              np.broadcast_to(c, ap.shape), a + w_ac[..., None] * ac, b + w_bc[..., None] * (c - b)]
    features = [1, 2, 4, 3, 6, 5]
    q = a + ab * (vb * denom)[..., None] + ac * (vc * denom)[..., None]
    feature = np.zeros(d1.shape, dtype=np.int64)
    done = np.zeros(d1.shape, dtype=bool)
    for case, point, f in zip(cases, points, features):
        take = case & ~done
        q = np.where(take[..., None], point, q)
        feature = np.where(take, f, feature)
        done |= take
    return q, feature


class _Part:
    def __init__(self, vertices, triangles, top):
        self.top = top
        a, b, c = (vertices[triangles[:, k]] for k in range(3))
        face = _unit(np.cross(b - a, c - a))
        vertex_normal = np.zeros_like(vertices)
        edges = {}
        for t, tri in enumerate(triangles):
            for k in range(3):
                i, j, m = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
                e1, e2 = _unit(vertices[j] - vertices[i]), _unit(vertices[m] - vertices[i])
                vertex_normal[i] += np.arccos(np.clip(e1 @ e2, -1.0, 1.0)) * face[t]
                key = (min(i, j), max(i, j))
                edges[key] = edges.get(key, 0) + face[t]
        normals = np.zeros((len(triangles), 7, 3))
        normals[:, 0] = face
        for t, tri in enumerate(triangles):
            for k in range(3):
                i, j = tri[k], tri[(k + 1) % 3]
                normals[t, 1 + k] = _unit(vertex_normal[i])
                normals[t, 4 + k] = _unit(edges[(min(i, j), max(i, j))])
        self.normals = normals
        self.a, self.b, self.c = a, b, c
        self.lo, self.hi = vertices[triangles].reshape(-1, 3).min(0), vertices[triangles].reshape(-1, 3).max(0)

    def distance(self, p, cutoff):
        q, feature = _nearest_on_triangles(p, self.a, self.b, self.c)
        e = p[:, None] - q
        d2 = (e * e).sum(-1)
        k = d2.argmin(1)
        rows = np.arange(len(p))
        best, e, feature = d2[rows, k], e[rows, k], feature[rows, k]
        found = best < cutoff * cutoff
        dist = np.sqrt(best)
        normal = self.normals[k, feature]
        sign = np.where((e * normal).sum(-1) < 0, -1.0, 1.0)
        away = np.where((dist > 1e-12)[:, None], e * (sign / np.where(dist > 1e-12, dist, 1))[:, None], self.normals[k, 0])
        return np.where(found, sign * dist, cutoff), np.where(found[:, None], away, 0.0)


def _in_part(p, top, angle):
    if not top:
        return p
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1], p[:, 2]], 1)


class Surface:
    """Signed distance to a closed triangle mesh (object frame), the top part's triangles
    (all three vertices top) turned by the articulation angle."""

    def __init__(self, vertices, triangles, vertex_top=None):
        v = np.asarray(vertices, dtype=np.float32).astype(np.float64)
        t = np.asarray(triangles, dtype=np.int64)
        top = np.zeros(len(t), dtype=bool) if vertex_top is None else np.asarray(vertex_top, dtype=bool)[t].all(1)
        self.parts = []
        for flag in (False, True):
            sel = t[top == flag]
            if len(sel):
                used, local = np.unique(sel, return_inverse=True)
                # The C++ numbers a part's vertices in order of first use; the distances do not depend on it.
                self.parts.append(_Part(v[used], local.reshape(-1, 3), flag))

    def box_distance(self, p, angle):
        out = np.full(len(p), np.inf)
        for part in self.parts:
            q = _in_part(p, part.top, angle)
            e = np.maximum(np.maximum(part.lo - q, 0), q - part.hi)
            out = np.minimum(out, np.sqrt((e * e).sum(-1)))
        return out

    def distance(self, p, angle, cutoff):
        """Signed distances [P] (cutoff where farther) and the unit directions [P, 3] in which they grow."""
        best, away = np.full(len(p), float(cutoff)), np.zeros((len(p), 3))
        c, s = np.cos(angle), np.sin(angle)
        for part in self.parts:
            d, direction = part.distance(_in_part(p, part.top, angle), cutoff)
            if part.top:
                direction = np.stack([c * direction[:, 0] + s * direction[:, 1], c * direction[:, 1] - s * direction[:, 0],
                                      direction[:, 2]], 1)
            better = d < best
            best, away = np.where(better, d, best), np.where(better[:, None], direction, away)
        return best, away


def _rot6d(x):
    """float32 [..., 6] -> float32 [..., 3, 3] (rotation.hpp's rot6d_to_matrix)."""
    return rot6d_to_rotmat(torch.as_tensor(np.asarray(x, dtype=np.float32))).numpy()


def _to_rot6d(r):
    return np.asarray(r, dtype=np.float32)[..., :, :2].reshape(*np.shape(r)[:-2], 6)


def _axis_rotation(axis, angle):
    """rotation.hpp's axis_angle_to_matrix of float(axis * angle): Rodrigues in double, rounded to float32."""
    aa = (np.asarray(axis, dtype=np.float64) * angle).astype(np.float32).astype(np.float64)
    t = float(np.sqrt((aa * aa).sum()))
    if t < 1e-12:
        return np.eye(3, dtype=np.float32)
    x, y, z = aa / t
    c, s = np.cos(t), np.sin(t)
    k = 1 - c
    return np.array([[k * x * x + c, k * x * y - s * z, k * x * z + s * y],
                     [k * x * y + s * z, k * y * y + c, k * y * z - s * x],
                     [k * x * z - s * y, k * y * z + s * x, k * z * z + c]]).astype(np.float32)


def _forward(layer, params):
    with torch.no_grad():
        verts, joints = layer.forward_network(torch.as_tensor(np.asarray(params, dtype=np.float32)))
    return verts.numpy().astype(np.float64), joints.numpy().astype(np.float64)


def _smooth(x, sigma):
    if sigma <= 0 or len(x) < 2:
        return x
    r = int(3 * sigma + 0.5)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    idx = np.clip(np.arange(len(x))[:, None] + np.arange(-r, r + 1)[None], 0, len(x) - 1)
    return np.einsum("k,fk...->f...", k, x[idx])


class _Hand:
    def __init__(self, layer, right, options):
        self.layer = layer
        nj = 16
        rest = np.zeros((1, 3 + 6 * nj), dtype=np.float32)
        rest[0, 3::6] = 1
        rest[0, 6::6] = 1
        verts, joints = _forward(layer, rest)
        j = joints[0].astype(np.float32).astype(np.float64)
        fwd = _unit(j[4] - j[0])
        lat = j[1] - j[7]
        lat = _unit(lat - (lat @ fwd) * fwd)
        palm = np.cross(lat, fwd) * (1.0 if right else -1.0)
        self.flex = np.zeros((5, 3))
        for k in range(4):
            self.flex[k] = _unit(np.cross(_unit(j[2 + 3 * k] - j[1 + 3 * k]), palm))
        centre = j[0] + 0.55 * ((j[1] + j[4] + j[7] + j[10]) / 4 - j[0]) + 0.045 * palm + 0.02 * fwd
        thumb = _unit(j[14] - j[13])
        m = centre - j[13]
        m = _unit(m - (m @ thumb) * thumb)
        self.flex[4] = _unit(np.cross(thumb, m))
        self.opposition, self.adduction = fwd * (-1.0 if right else 1.0), palm
        self.tips = layer.tip_vertices.numpy()
        self.finger_vertex = []
        for k in range(5):
            curled = self.move(rest[0], k, (options.curl_max, 0.0, 0.0))
            moved, _ = _forward(layer, curled[None])
            self.finger_vertex.append(np.linalg.norm(moved[0] - verts[0], axis=1) > 1e-4)

    def move(self, x, finger, m):
        """One hand vector with finger k turned by (curl, opposition, adduction) (settle.hpp's move_finger)."""
        x = np.array(x, dtype=np.float32)
        curl, opposition, adduction = m
        turn = _axis_rotation(self.flex[finger], curl / 3)
        for k in range(3):
            at = 3 + 6 * (1 + 3 * finger + k)
            r = _rot6d(x[at:at + 6]) @ turn
            if k == 0 and finger == 4 and (opposition != 0 or adduction != 0):
                r = (_axis_rotation(self.opposition, opposition) @ _axis_rotation(self.adduction, adduction)) @ r
            elif k == 0 and adduction != 0:
                r = _rot6d(x[at:at + 6]) @ (_axis_rotation(self.adduction, adduction) @ turn)
            x[at:at + 6] = _to_rot6d(r)
        return x


class _Object:
    def __init__(self, params, convention):
        rotation, articulated = convention
        x = np.asarray(params, dtype=np.float32)
        r = _rot6d(x[:, 3:9]).astype(np.float64)
        self.rot = np.swapaxes(r, 1, 2) if rotation == "transpose" else r
        self.t = x[:, :3].astype(np.float64)
        self.angle = x[:, 9].astype(np.float64) if articulated else np.zeros(len(x))

    def to_object(self, f, w):
        return (w - self.t[f]) @ self.rot[f]

    def to_world(self, f, d):
        return d @ self.rot[f].T


def _nearest(surface, obj, f, verts, cutoff, only=None):
    """(distance, away, out) of settle.hpp's nearest_vertex."""
    p = obj.to_object(f, verts if only is None else verts[only])
    d, away = surface.distance(p, obj.angle[f], cutoff)
    world = obj.to_world(f, away)
    inside = d < 0
    out = -(d[inside, None] * world[inside]).sum(0) if inside.any() else np.zeros(3)
    k = int(d.argmin()) if len(d) else 0
    if not len(d) or d[k] >= cutoff:
        return float(cutoff), np.zeros(3), out
    return float(d[k]), world[k], out


def _moving(obj, points, top, fps, hold_speed):
    p = np.asarray(points, dtype=np.float32).astype(np.float64)
    posed = []
    for f in range(len(obj.t)):
        q = p.copy()
        if top is not None and np.any(top):
            c, s = np.cos(obj.angle[f]), np.sin(obj.angle[f])
            sel = np.asarray(top, dtype=bool)
            x, y = p[sel, 0].copy(), p[sel, 1].copy()
            q[sel, 0], q[sel, 1] = c * x + s * y, c * y - s * x
        posed.append(q @ obj.rot[f].T + obj.t[f])
    posed = np.array(posed)
    n = len(posed)
    fast = np.zeros(n, dtype=bool)
    for f in range(n if n > 1 else 0):
        a, b = max(f - 1, 0), min(f + 1, n - 1)
        fast[f] = np.sqrt((((posed[b] - posed[a]) / (b - a)) ** 2).sum(1).max()) * fps > hold_speed
    return fast | np.r_[False, fast[:-1]] | np.r_[fast[1:], False]


def _translate(hand, surface, obj, moving, params, o):
    verts, _ = _forward(hand.layer, params)
    move = np.zeros((len(params), 3))
    for f in range(len(params)):
        d, away, out = _nearest(surface, obj, f, verts[f], o.reach)
        hold = moving[f] and d < o.reach
        if not hold and d >= -o.push_depth:
            continue
        by = (-o.grip_depth if hold else -o.push_slack) - d
        way = away
        if by > 0 and out @ out > 0:
            way = _unit(out)
            by /= max(way @ away, 0.3)
        move[f] = by * way
    move = _smooth(move, o.smooth_frames)
    params = params.copy()
    params[:, :3] = (params[:, :3].astype(np.float64) + move).astype(np.float32)
    return params


def _curl(hand, surface, obj, moving, params, o):
    verts, _ = _forward(hand.layer, params)
    spacing = (o.curl_max - o.curl_min) / (o.curl_levels - 1)
    grid = [o.curl_min + spacing * l for l in range(o.curl_levels)]
    moves = np.zeros((len(params), 5, 3))
    for f in range(len(params)):
        if not moving[f] or _nearest(surface, obj, f, verts[f], o.reach)[0] >= o.reach:
            continue
        best = [(np.inf, 0.0, (0.0, 0.0, 0.0)) for _ in range(5)]  # cost, tip, move

        def search(tries):
            rows = [(k, m) for k in range(5) for m in tries[k]]
            if not rows:
                return
            cv, _ = _forward(hand.layer, np.stack([hand.move(params[f], k, m) for k, m in rows]))
            for (k, m), v in zip(rows, cv):
                depth = _nearest(surface, obj, f, v, o.reach, hand.finger_vertex[k])[0]
                if depth <= -o.finger_depth:
                    continue
                tip = float(surface.distance(obj.to_object(f, v[hand.tips[k]][None]), obj.angle[f], o.reach)[0][0])
                cost = abs(tip - o.tip_gap) + o.curl_cost * (abs(m[0]) + abs(m[1]) + abs(m[2]))
                if cost < best[k][0]:
                    best[k] = (cost, tip, m)
        search([[(a, 0.0, 0.0) for a in grid] for _ in range(5)])
        t, sp = o.thumb_turn, o.finger_spread
        bases = {4: [(0, -t), (0, t), (t, -t), (t, 0), (t, t), (2 * t, -t), (2 * t, 0), (2 * t, t)]}
        search([[] if np.isfinite(best[k][0]) and best[k][1] < o.tip_gap + o.spread_above else
                [(a, float(op), float(ad)) for op, ad in bases.get(k, [(0, -sp), (0, sp)]) for a in grid] for k in range(5)])
        search([[(best[k][2][0] + spacing * l / 4, best[k][2][1], best[k][2][2]) for l in range(-4, 5)] for k in range(5)])
        for k in range(5):
            if np.isfinite(best[k][0]) and best[k][1] < o.tip_reach:
                moves[f, k] = best[k][2]
    moves = _smooth(moves, o.smooth_frames / 2)
    return np.stack([_apply(hand, params[f], moves[f]) for f in range(len(params))])


def _apply(hand, x, moves):
    for k in range(5):
        if moves[k].any():  # untouched joints keep their vectors as they are
            x = hand.move(x, k, tuple(moves[k]))
    return np.asarray(x, dtype=np.float32)


def settle_hands(surface, object_params, points, point_top, convention, layers, params, fps=30.0, options=None):
    """The settled hand vectors {side: [L, 99] float32} of ``params`` {side: [L, 99]} (present
    hands), ``layers`` {side: reference.mano.ManoLayer}, ``convention`` (rotation, articulated)."""
    o = options or Options()
    obj = _Object(object_params, convention)
    moving = _moving(obj, points, point_top, fps, o.hold_speed)
    out = {}
    for side in ("left", "right"):
        if side not in params:
            continue
        hand = _Hand(layers[side], side == "right", o)
        x = np.asarray(params[side], dtype=np.float32)
        for _ in range(o.settle_passes):
            x = _translate(hand, surface, obj, moving, x, o)
        x = _curl(hand, surface, obj, moving, x, o)
        out[side] = _translate(hand, surface, obj, moving, x, o)
    return out
