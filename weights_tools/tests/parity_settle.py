"""Reference values for tests/unit/test_settle.cpp (settling, include/text2hoi/settle.hpp).

    /usr/bin/python3 weights_tools/tests/parity_settle.py OUT.t2h.gguf

The hand layers are the embedded default's open hand (models/text2hoi-default.t2h.gguf);
the conventions ARCTIC's (direct rotation, an articulation angle). Cases, each 8 frames
at 30 fps, tensors "case.<name>.<part>" (vertices, triangles, top, object, points, and
for each present hand <side> (input) and <side>_settled (reference.settle's output)):
  cylinder  a 16-sided closed cylinder lifted from frame 4 on; the right hand 15 mm off
            its side, carried with it (pulled onto it, fingers curled), the left hand
            6 mm inside it (pushed out on the still frames, gripping on the moving ones)
  lidbox    a box whose lid (the top part) turns about the hinge from frame 3 on, the
            right hand 10 mm off the lid
"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
import t2h_gguf  # noqa: E402
from reference import load, settle  # noqa: E402
from reference.mano import ManoLayer  # noqa: E402
from stages import geometry as geometry_stage, hand as hand_stage  # noqa: E402

DEFAULT = os.path.join(os.path.dirname(os.path.dirname(HERE)), "models", "text2hoi-default.t2h.gguf")
FRAMES = 8
CONVENTION = ("direct", True)


def cylinder(radius, height, segments):
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], 1)
    v = np.concatenate([np.c_[ring, np.full(segments, -height / 2)], np.c_[ring, np.full(segments, height / 2)],
                        [[0, 0, -height / 2], [0, 0, height / 2]]])
    t = []
    for i in range(segments):
        j = (i + 1) % segments
        t += [[i, j, segments + j], [i, segments + j, segments + i],  # side, outward
              [2 * segments, j, i], [2 * segments + 1, segments + i, segments + j]]  # caps
    return v, np.array(t)


def box(lo, hi):
    """A closed box with outward winding, each face split in 2 x 2 squares."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    verts, tris = [], []
    for axis in range(3):
        u, w = (axis + 1) % 3, (axis + 2) % 3
        for side, value in ((-1, lo[axis]), (1, hi[axis])):
            base = len(verts)
            for i in range(3):
                for j in range(3):
                    p = np.empty(3)
                    p[axis], p[u], p[w] = value, lo[u] + (hi[u] - lo[u]) * i / 2, lo[w] + (hi[w] - lo[w]) * j / 2
                    verts.append(p)
            for i in range(2):
                for j in range(2):
                    a, b, c, d = (base + 3 * i + j, base + 3 * (i + 1) + j, base + 3 * (i + 1) + j + 1, base + 3 * i + j + 1)
                    tris += [[a, b, c], [a, c, d]] if side > 0 else [[a, c, b], [a, d, c]]
    return np.array(verts), np.array(tris)


def rest(layer):
    x = np.zeros((1, 99), dtype=np.float32)
    x[0, 3::6] = 1
    x[0, 6::6] = 1
    verts, joints = layer.forward_network(__import__("torch").as_tensor(x))
    return x[0], verts[0].numpy().astype(np.float64), joints[0].numpy().astype(np.float64)


def palm_frame(joints, right):
    f = joints[4] - joints[0]
    f /= np.linalg.norm(f)
    lat = joints[1] - joints[7]
    lat -= lat @ f * f
    lat /= np.linalg.norm(lat)
    palm = np.cross(lat, f) * (1 if right else -1)
    centre = joints[0] + 0.55 * ((joints[1] + joints[4] + joints[7] + joints[10]) / 4 - joints[0])
    return f, lat, palm, centre


def pose_vector(rot, t, angle):
    return np.r_[t, rot[:, :2].reshape(-1), angle].astype(np.float32)


def nearest_distance(surface, rot, t, angle, verts):
    return float(surface.distance((verts - t) @ rot, angle, 0.2)[0].min())


def place(surface, rot, t, angle, verts, toward, target):
    """The shift along `toward` (a unit vector towards the object) that puts the nearest of
    the hand vertices `target` (m, signed) from the object posed by (rot, t, angle)."""
    s = np.zeros(3)
    for _ in range(30):
        s = s + (nearest_distance(surface, rot, t, angle, verts + s) - target) * toward
    return s


def make_cases(layers):
    cases = {}
    x_r, v_r, j_r = rest(layers["right"])
    x_l, v_l, j_l = rest(layers["left"])
    f, lat, palm, centre = palm_frame(j_r, True)

    # Cylinder: axis along the right hand's lateral direction, in front of its palm.
    verts, tris = cylinder(0.035, 0.14, 16)
    surface = settle.Surface(verts, tris)
    rot = np.stack([palm, np.cross(lat, palm), lat], 1)  # object x -> palm normal, z -> lateral
    t0 = centre + 0.06 * palm
    _, _, _, centre_l = palm_frame(j_l, False)
    toward = (t0 - centre_l) / np.linalg.norm(t0 - centre_l)
    lift = np.array([max(k - 3, 0) * 0.02 for k in range(FRAMES)])[:, None] * f  # 60 cm/s from frame 4
    obj = np.stack([pose_vector(rot, t0 + lift[k], 0.0) for k in range(FRAMES)])
    right = np.repeat(x_r[None], FRAMES, 0)
    right[:, :3] = place(surface, rot, t0, 0.0, v_r, palm, 0.015) + lift
    left = np.repeat(x_l[None], FRAMES, 0)
    left[:, :3] = place(surface, rot, t0, 0.0, v_l, toward, -0.006) + lift
    cases["cylinder"] = dict(vertices=verts, triangles=tris, top=np.zeros(len(verts)), object=obj,
                             hands={"right": right, "left": left})

    # Lid box: the hinge is the object's z axis; the lid a plate on the body's y = 0 face.
    body_v, body_t = box([0, 0.002, 0], [0.10, 0.08, 0.05])
    lid_v, lid_t = box([0, -0.01, 0], [0.10, 0.0, 0.05])
    verts = np.concatenate([body_v, lid_v])
    tris = np.concatenate([body_t, lid_t + len(body_v)])
    top = np.r_[np.zeros(len(body_v)), np.ones(len(lid_v))]
    surface = settle.Surface(verts, tris, top)
    rot = np.stack([lat, palm, np.cross(lat, palm)], 1)  # object y -> palm normal: the lid faces the palm
    t0 = centre + 0.03 * palm - 0.05 * lat
    angle = np.array([max(k - 2, 0) * 0.06 for k in range(FRAMES)])
    obj = np.stack([pose_vector(rot, t0, a) for a in angle])
    right = np.repeat(x_r[None], FRAMES, 0)
    right[:, :3] = place(surface, rot, t0, 0.0, v_r, palm, 0.010)
    cases["lidbox"] = dict(vertices=verts, triangles=tris, top=top, object=obj, hands={"right": right})
    return cases


def main(out_path):
    f = t2h_gguf.read(DEFAULT)
    flat = bool(f.value("text2hoi.hand.flat_hand_mean"))
    models, layers = {}, {}
    for side in ("right", "left"):
        models[side], tips = load.mano_model(f, side)
        layers[side] = ManoLayer(models[side], flat, tips)
    w = t2h_gguf.Writer(model_kind="test", name="settle references", tool="weights_tools/tests/parity_settle.py")
    hand_stage.export(w, models, flat_hand_mean=flat, tip_vertices=tips)
    geometry_stage.export(w, "arctic")
    for name, c in make_cases(layers).items():
        verts = c["vertices"].astype(np.float32)
        surface = settle.Surface(verts, c["triangles"], c["top"])
        out = settle.settle_hands(surface, c["object"], verts, c["top"], CONVENTION, layers, c["hands"])
        k = f"case.{name}."
        w.add_tensor(k + "vertices", verts, "f32")
        w.add_tensor(k + "triangles", c["triangles"].astype(np.int32), "i32")
        w.add_tensor(k + "top", c["top"].astype(np.int32), "i32")
        w.add_tensor(k + "object", c["object"], "f32")
        for side, x in c["hands"].items():
            w.add_tensor(k + side, x.astype(np.float32), "f32")
            w.add_tensor(k + side + "_settled", out[side], "f32")
            moved = np.abs(out[side][:, :3] - x[:, :3]).max()
            print(f"  {name} {side}: translation moved up to {moved * 1000:.1f} mm, rot6d up to "
                  f"{np.abs(out[side][:, 3:] - x[:, 3:]).max():.3f}")
    w.write(out_path)
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main(sys.argv[1])
