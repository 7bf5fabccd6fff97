"""The CLI places a user's mesh (include/text2hoi/placement.hpp) the way the catalogue's objects sit.

    /usr/bin/python3 tests/cli_placement.py BUILD/examples/text2hoi WORK_DIR

On the embedded default model (z up, meshes on their base), 2 diffusion steps, 8 frames:
one bottle-like box (4 × 4 × 12 cm) written as a y-up OBJ in centimetres, a z-up OBJ in
metres off-centre, a y-up GLB in millimetres and an x-up PLY in inches. Each run's JSON
placement must map the file's vertices onto the same placed box (upright, 12 cm tall, on
z = 0, centred), the notice must say what was done, --keep-placement must give the
identity and the numbers of a mesh that needed no placement, and bad options exit 2.
"""

import json
import os
import struct
import subprocess
import sys

import numpy as np

CORNERS = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=np.float64)
FACES = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4], [2, 6, 3], [3, 6, 7], [0, 4, 2],
                  [2, 4, 6], [1, 3, 5], [3, 7, 5]])
PLACED = (CORNERS - [0.5, 0.5, 0]) * [0.04, 0.04, 0.12]  # metres, z up, on its base, centred

# The placed box's rotation from each up axis onto +z (placed = R @ file), inverted to write the file.
TURNS = {"y": np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), "z": np.eye(3), "x": np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]])}


def file_vertices(up, unit_metres, offset):
    return (PLACED @ TURNS[up]) / unit_metres + offset  # R^-1 = R^T, row vectors


def write_obj(path, v):
    with open(path, "w") as f:
        f.writelines(f"v {a!r} {b!r} {c!r}\n" for a, b, c in v)
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in FACES)


def write_ply(path, v):
    with open(path, "w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
                f"element face {len(FACES)}\nproperty list uchar int vertex_indices\nend_header\n")
        f.writelines(f"{a!r} {b!r} {c!r}\n" for a, b, c in v)
        f.writelines(f"3 {a} {b} {c}\n" for a, b, c in FACES)


def write_glb(path, v):
    pos = v.astype("<f4").tobytes()
    idx = FACES.astype("<u2").tobytes()
    idx += b"\0" * (-len(idx) % 4)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"byteLength": len(pos) + len(idx)}],
           "bufferViews": [{"buffer": 0, "byteLength": len(pos)}, {"buffer": 0, "byteOffset": len(pos), "byteLength": len(idx)}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
                          "min": v.min(0).astype(np.float32).tolist(), "max": v.max(0).astype(np.float32).tolist()},
                         {"bufferView": 1, "componentType": 5123, "count": FACES.size, "type": "SCALAR"}]}
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    bin_ = pos + idx
    with open(path, "wb") as f:
        f.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + 8 + len(bin_)))
        f.write(struct.pack("<II", len(js), 0x4E4F534A) + js)
        f.write(struct.pack("<II", len(bin_), 0x004E4942) + bin_)


def generate(cli, work, name, mesh, *options):
    out = os.path.join(work, name)
    cmd = [cli, "generate", "Pick up the bottle with your right hand.", "--object", mesh, "--steps", "2", "--frames", "8",
           "--threads", "2", "--quiet", "--force", "--out", out + ".glb", "--json", out + ".json", *options]
    run = subprocess.run(cmd, capture_output=True, text=True)
    return run, (json.load(open(out + ".json")) if run.returncode == 0 else None)


def placed_by(doc, v):
    p = doc["object"]["placement"]
    return p["scale"] * v @ np.array(p["rotation"]).reshape(3, 3).T + p["translation"]


def main(cli, work):
    os.makedirs(work, exist_ok=True)
    failures = []

    def check(ok, what):
        print(("ok    " if ok else "FAIL  ") + what)
        if not ok:
            failures.append(what)

    cases = [  # name, writer, up, unit (m), offset (file units), options, notice words
        ("y_up_cm.obj", write_obj, "y", 0.01, [30, 5, -12], [], ["turned +y up", "read as centimetres", "stood on the table"]),
        ("z_up_m.obj", write_obj, "z", 1.0, [0.4, -0.3, 0.9], ["--up", "z"], ["stood on the table"]),
        ("y_up_mm.glb", write_glb, "y", 0.001, [0, 100, 0], ["--units", "mm"], ["glTF's convention", "read as mm"]),
        ("x_up_in.ply", write_ply, "x", 0.0254, [1, 2, 3], ["--up", "x", "--units", "in"], ["turned +x up (as given)", "read as in"]),
    ]
    for name, writer, up, unit, offset, options, words in cases:
        path = os.path.join(work, name)
        v = file_vertices(up, unit, offset)
        writer(path, v)
        run, doc = generate(cli, work, name.replace(".", "_"), path, *options)
        check(run.returncode == 0, f"{name}: generated ({run.stderr.strip()[-200:] if run.returncode else 'rc 0'})")
        if doc is None:
            continue
        err = np.abs(placed_by(doc, v) - PLACED).max()
        check(err < 1e-6, f"{name}: the JSON's placement maps the file onto the placed box (error {err:.2e} m)")
        notice = doc["object"]["placement"]["notice"]
        check(all(w in notice for w in words) and notice in " ".join(doc["notices"]) and notice in run.stderr,
              f"{name}: the notice says {words} (and is printed): {notice!r}")

    # --keep-placement: the identity, and the numbers of a mesh that needed no placement.
    path = os.path.join(work, "placed.obj")
    write_obj(path, PLACED)
    _, needs_none = generate(cli, work, "placed_up_z", path, "--up", "z")
    _, kept = generate(cli, work, "placed_kept", path, "--keep-placement")
    p = kept["object"]["placement"]
    check(p["scale"] == 1 and p["rotation"] == [1, 0, 0, 0, 1, 0, 0, 0, 1] and p["translation"] == [0, 0, 0] and not p["notice"],
          "--keep-placement: the identity, no notice")
    check(needs_none["object"]["placement"] == p, "an upright, graspable, centred z-up mesh on its base needs no placement")
    same = all(needs_none[k] == kept[k] for k in ("object", "right", "contact"))
    check(same, "--keep-placement gives the same numbers as the mesh that needed no placement")
    off = os.path.join(work, "off.obj")
    write_obj(off, file_vertices("z", 1.0, [0.3, 0, 0]))
    _, kept_off = generate(cli, work, "off_kept", off, "--keep-placement")
    check(np.allclose(np.array(kept_off["contact"]["points"]).mean(0)[0], 0.3, atol=0.02),
          "--keep-placement keeps an off-centre mesh where it is")

    for options, message in ((["--up", "w"], "an up axis is x, y, z"), (["--units", "ft"], "a unit is m, cm, mm or in"),
                             (["--fit", "9"], "--fit must be a size in metres"),
                             (["--keep-placement", "--up", "z"], "--keep-placement keeps the file's numbers"),
                             (["--units", "cm", "--fit", "0.1"], "give --units or --fit, not both")):
        run, _ = generate(cli, work, "bad", path, *options)
        check(run.returncode == 2 and message in run.stderr, f"{' '.join(options)}: exit 2, '{message}'")
    run = subprocess.run([cli, "generate", "Pick up the mug.", "--up", "z", "--out", os.path.join(work, "never.glb")],
                         capture_output=True, text=True)
    check(run.returncode == 2 and "apply to a mesh file" in run.stderr, "--up without a mesh file: exit 2")

    print(f"{len(cases) * 3 + 9 - len(failures)} passed, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
