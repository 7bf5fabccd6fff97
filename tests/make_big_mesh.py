"""A closed sphere of about N triangles, for measuring what large meshes cost (issue #38).

    /usr/bin/python3 tests/make_big_mesh.py OUT.obj|OUT.ply TRIANGLES [--radius METRES]

A latitude-longitude sphere (radius 5 cm by default, a graspable size): `rings` bands of
`2 rings` segments, the poles fanned, so 4 rings² - 4 rings triangles; rings is chosen
so that the count is at least TRIANGLES. .obj is written as text, .ply as binary
little-endian; both in a few streamed blocks (no whole-file string in memory).
"""

import argparse
import math
import sys

import numpy as np


def sphere(triangles, radius):
    rings = max(2, math.ceil((1 + math.sqrt(1 + triangles)) / 2))
    segments = 2 * rings
    theta = (np.arange(1, rings) / rings * np.pi)[:, None]
    phi = (np.arange(segments) / segments * 2 * np.pi)[None, :]
    body = np.stack(np.broadcast_arrays(np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)), -1)
    vertices = np.concatenate([body.reshape(-1, 3), [[0, 0, 1], [0, 0, -1]]]) * radius
    north, south = len(vertices) - 2, len(vertices) - 1
    r = np.arange(rings - 2)[:, None]
    c = np.arange(segments)[None, :]
    a, b = r * segments + c, r * segments + (c + 1) % segments
    quads = np.stack([a, a + segments, b + segments, a, b + segments, b], -1).reshape(-1, 3)
    c = np.arange(segments)
    last = (rings - 2) * segments
    caps = np.concatenate([np.stack([np.full(segments, north), (c + 1) % segments, c], -1),
                           np.stack([np.full(segments, south), last + c, last + (c + 1) % segments], -1)])
    return vertices.astype(np.float32), np.concatenate([quads, caps]).astype(np.int32)


def write_obj(path, vertices, faces, block=1 << 20):
    with open(path, "w") as f:
        for s in range(0, len(vertices), block):
            np.savetxt(f, vertices[s:s + block], fmt="v %.7g %.7g %.7g")
        for s in range(0, len(faces), block):
            np.savetxt(f, faces[s:s + block] + 1, fmt="f %d %d %d")


def write_ply(path, vertices, faces):
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\nproperty float x\nproperty float y\n"
              f"property float z\nelement face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    rows = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
    rows["n"], rows["i"] = 3, faces
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(vertices.astype("<f4").tobytes())
        f.write(rows.tobytes())


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    p.add_argument("triangles", type=int)
    p.add_argument("--radius", type=float, default=0.05)
    args = p.parse_args()
    vertices, faces = sphere(args.triangles, args.radius)
    if args.out.endswith(".obj"):
        write_obj(args.out, vertices, faces)
    elif args.out.endswith(".ply"):
        write_ply(args.out, vertices, faces)
    else:
        sys.exit("make_big_mesh: OUT must end in .obj or .ply")
    print(f"{args.out}: {len(vertices)} vertices, {len(faces)} triangles")


if __name__ == "__main__":
    main()
