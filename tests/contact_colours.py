"""The GLB's contact colours against what the GLB itself shows and against the JSON.

    python3 tests/contact_colours.py CLI WORK

For each case (a catalogue mug, a low-poly cylinder given as a mesh, the articulated
lidded box), generates with the CLI on the embedded default model, then reads the GLB
back (hands: morph targets per frame; object parts: nodes animated by translation and
rotation) and checks, by brute force in numpy:
- every object vertex's colour is the heat colour of how near a hand vertex came to it
  over the frames (1 within 4 mm, 0 beyond 2 cm: include/text2hoi/touch.hpp),
- the JSON's contact.touch of each sampled point equals that of the GLB vertex at it,
- the low-poly cylinder is drawn cut finely enough that no edge is longer than 1 cm,
- some vertex is touched (red) and most of the object is not.
"""

import json
import os
import struct
import subprocess
import sys

import numpy as np

from checks import Checks

TOUCHING, NONE = 0.004, 0.02


def read_glb(path):
    data = open(path, "rb").read()
    length = struct.unpack_from("<I", data, 12)[0]
    gltf = json.loads(data[20:20 + length])
    binary = data[20 + length + 8:]

    def accessor(i):
        a = gltf["accessors"][i]
        view = gltf["bufferViews"][a["bufferView"]]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[a["type"]]
        dtype = {5126: np.float32, 5125: np.uint32, 5123: np.uint16}[a["componentType"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        values = np.frombuffer(binary, dtype, a["count"] * width, start)
        return values.reshape(a["count"], width) if width > 1 else values

    return gltf, accessor


def quaternion_matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def scene(path):
    """Per frame the hands' vertices [frames, V, 3]; per object part its rest positions,
    colours and per-frame world positions [frames, V, 3] (all in glTF axes)."""
    gltf, accessor = read_glb(path)
    channels = {}
    animation = gltf["animations"][0]
    for c in animation["channels"]:
        channels[(c["target"]["node"], c["target"]["path"])] = accessor(animation["samplers"][c["sampler"]]["output"])
    hands, parts = [], {}
    for n, node in enumerate(gltf["nodes"]):
        primitive = gltf["meshes"][node["mesh"]]["primitives"][0]
        rest = accessor(primitive["attributes"]["POSITION"]).astype(np.float64)
        if "targets" in primitive:  # a hand: frame 0 is the rest, frame f adds target f − 1
            deltas = [accessor(t["POSITION"]) for t in primitive["targets"]]
            hands.append(np.stack([rest] + [rest + d for d in deltas]))
            continue
        rotations, translations = channels[(n, "rotation")], channels[(n, "translation")]
        world = np.stack([rest @ quaternion_matrix(q).T + t for q, t in zip(rotations, translations)])
        parts[node["name"]] = dict(rest=rest, world=world, colors=accessor(primitive["attributes"]["COLOR_0"]),
                                   triangles=accessor(primitive["indices"]).reshape(-1, 3))
    return np.concatenate(hands, axis=1), parts


def heat(p):
    p = np.clip(p, 0, 1)[:, None]
    return np.where(p < 0.5, np.hstack([2 * p, 2 * p, np.ones_like(p)]), np.hstack([np.ones_like(p), 2 - 2 * p, 2 - 2 * p]))


def touch_of(world, hands):
    nearest = np.full(world.shape[1], np.inf)
    for f in range(world.shape[0]):
        d2 = ((world[f][:, None, :] - hands[f][None, :, :]) ** 2).sum(-1)
        nearest = np.minimum(nearest, np.sqrt(d2.min(1)))
    return np.clip((NONE - nearest) / (NONE - TOUCHING), 0, 1)


def cylinder_obj(path, segments=32, radius=0.03, height=0.10):
    """A low-poly cylinder as CAD tools write one: 66 vertices, the side one strip of long triangles."""
    lines = []
    for z in (0, height):
        lines += [f"v {radius * np.cos(2 * np.pi * i / segments):.6f} {radius * np.sin(2 * np.pi * i / segments):.6f} {z}" for i in range(segments)]
    lines += [f"v 0 0 0", f"v 0 0 {height}"]
    for i in range(segments):
        j = (i + 1) % segments
        lines += [f"f {i + 1} {j + 1} {j + segments + 1}", f"f {i + 1} {j + segments + 1} {i + segments + 1}",
                  f"f {2 * segments + 1} {j + 1} {i + 1}", f"f {2 * segments + 2} {i + segments + 1} {j + segments + 1}"]
    open(path, "w").write("\n".join(lines) + "\n")


def main(cli, work):
    os.makedirs(work, exist_ok=True)
    check = Checks()
    cylinder = os.path.join(work, "cylinder.obj")
    cylinder_obj(cylinder)
    cases = [("mug", "Pick up the mug with your right hand.", ["--object", "mug"]),
             ("cylinder", "Pick up the cylinder with your right hand.", ["--object", cylinder, "--up", "z", "--units", "m"]),
             ("lidded_box", "Open the lidded box with your right hand.", ["--object", "lidded box"])]
    for name, prompt, extra in cases:
        out = os.path.join(work, name)
        run = subprocess.run([cli, "generate", prompt, *extra, "--steps", "20", "--sampler", "ddim", "--seed", "2", "--threads", "2",
                              "--quiet", "--force", "--out", out + ".glb", "--json", out + ".json"], capture_output=True, text=True)
        if not check(run.returncode == 0, f"{name}: generated (rc {run.returncode}) {run.stderr.strip()[-300:]}"):
            continue
        hands, parts = scene(out + ".glb")
        result = json.load(open(out + ".json"))
        touch = {part: touch_of(p["world"], hands) for part, p in parts.items()}
        for part, p in parts.items():
            error = np.abs(p["colors"] - heat(touch[part])).max()
            check(error < 1e-3, f"{name} {part}: {len(p['rest'])} vertex colours are the touch the GLB shows (largest difference {error:.1e})")
        # The JSON's points (model frame, z-up → glTF's (x, z, −y)) at GLB vertices: the same touch.
        points = np.array(result["contact"]["points"], dtype=np.float64)
        points = np.stack([points[:, 0], points[:, 2], -points[:, 1]], axis=1)
        rest = np.concatenate([p["rest"] for p in parts.values()])
        glb_touch = np.concatenate([touch[part] for part in parts])
        json_touch = np.array(result["contact"]["touch"])
        distance = np.sqrt(((points[:, None, :] - rest[None, :, :]) ** 2).sum(-1))
        at_vertex = distance.min(1) < 1e-6
        difference = np.abs(json_touch[at_vertex] - glb_touch[distance.argmin(1)[at_vertex]]).max()
        check(at_vertex.sum() > 0 and difference < 1e-3,
              f"{name}: contact.touch of the {at_vertex.sum()} points at GLB vertices is theirs (largest difference {difference:.1e})")
        red = (glb_touch >= 1).mean()
        check(0 < red < 0.5, f"{name}: {100 * red:.1f} % of the object's vertices touched, the rest not")
        if name == "cylinder":
            longest = max(np.linalg.norm(p["rest"][p["triangles"][:, a]] - p["rest"][p["triangles"][:, b]], axis=1).max()
                          for p in parts.values() for a, b in ((0, 1), (1, 2), (2, 0)))
            check(longest <= 0.0101, f"cylinder: drawn with edges up to {100 * longest:.2f} cm (its file's side is 10 cm long)")
    print(f"{check.passed} passed, {check.failed} failed")
    return 1 if check.failed else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
