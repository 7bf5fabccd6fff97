"""Meshes as users bring them: other units, up axes, origins and formats, each with its
twin placed by hand, so that what the CLI does with the raw file can be compared with
what it should do.

    meshes = foreign_meshes.build()                    # [ForeignMesh]
    raw, twin = foreign_meshes.write(mesh, directory)  # the raw file and the twin (OBJ)
    vertices, faces, top = foreign_meshes.read_mesh(raw)   # OBJ, PLY (ascii, binary) or GLB

Each twin is what a careful user would pass: metres, z up, its lowest point at z = 0, its
footprint (the x, y bounding box) centred on the origin, a plausible size. The raw file
holds the same mesh as ``raw = R^T (twin - translation) / scale`` (float32 in the file), so
``twin = scale * R @ raw + translation``: ``transform()`` gives (scale, R, translation),
the placement the CLI should find (the JSON's ``object.placement`` says what it did).
R is the rotation that takes the file's up axis to +z: from +y the glTF convention's
(x, y, z) -> (x, -z, y) (a glTF asset's front, +z, then faces the person at -y), from -z a
half turn about x, from +x a quarter turn about y. ``unit`` is metres per file unit;
``unit_known`` is False for a normalised mesh (2 units across), whose true size no file
can say: the CLI can only make it plausible.

The meshes: the weight file's catalogue meshes (synth.objects' size 3: mug, bottle,
hammer) and procedural shapes (a torus, an elongated rounded box, a lumpy blob).
"""

import dataclasses
import json
import os
import struct

import numpy as np

from convert import read_obj
from random_model import blob_mesh, write_obj
from synth import objects

__all__ = ["ForeignMesh", "UP", "build", "transform", "write", "read_mesh", "write_ply", "write_glb"]

# The rotation taking each up axis to +z.
UP = {"+z": np.eye(3),
      "+y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
      "-z": np.diag([1.0, -1.0, -1.0]),
      "+x": np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]])}


@dataclasses.dataclass
class ForeignMesh:
    name: str          # file stem
    fmt: str           # obj, ply (ascii), ply-binary, glb
    source: str        # what the mesh is
    twin: np.ndarray   # [V, 3] float32, the placed-by-hand mesh
    faces: np.ndarray  # [F, 3] outward winding
    unit: float        # metres per file unit
    up: str            # the file's up axis (a key of UP)
    offset: np.ndarray  # [3] where the file puts the twin's origin (file units)
    unit_known: bool = True

    @property
    def raw(self):
        """[V, 3] float32: the file's numbers."""
        return ((self.twin.astype(np.float64) @ UP[self.up]) / self.unit + self.offset).astype(np.float32)

    @property
    def stated(self):
        """The CLI options a user states for this file: its up axis when it is not its format's
        default (+y for all three), its unit when it is inches (which the CLI never guesses)."""
        out = [] if self.up == "+y" else ["--up", self.up.lstrip("+")]
        return out + (["--units", "in"] if self.unit == 0.0254 else [])

    @property
    def filename(self):
        return f"{self.name}.{'ply' if self.fmt.startswith('ply') else self.fmt}"


def transform(mesh):
    """(scale, R [3, 3], translation [3]) with twin = scale * R @ raw + translation."""
    rot = UP[mesh.up]
    return mesh.unit, rot, -mesh.unit * rot @ mesh.offset


def _placed(vertices):
    """Vertices (z up, metres) with the lowest point at z = 0 and the footprint centred, float32."""
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    return (v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]).astype(np.float32)


def _torus(major, minor, rings=48, segments=24):
    """A closed torus about z, outward winding."""
    u = 2 * np.pi * np.arange(rings) / rings
    w = 2 * np.pi * np.arange(segments) / segments
    uu, ww = np.meshgrid(u, w, indexing="ij")
    r = major + minor * np.cos(ww)
    verts = np.stack([r * np.cos(uu), r * np.sin(uu), minor * np.sin(ww)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a, b = i * segments + j, ((i + 1) % rings) * segments + j
    c, d = ((i + 1) % rings) * segments + (j + 1) % segments, i * segments + (j + 1) % segments
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, faces


def build():
    """The foreign meshes (module docstring), in a fixed order."""
    mug, bottle, hammer = (objects.make(c, 3) for c in ("mug", "bottle", "hammer"))
    bar = objects.rounded_box([0.12, 0.025, 0.025], 0.004, 0.006)
    torus = _torus(0.045, 0.015)
    blob = blob_mesh(np.random.default_rng(7))
    blob_twin = _placed(blob[0])
    torus_twin = _placed(torus[0])
    # The normalised torus: 2 units across, centred on its bounding box.
    unit_torus = float((torus_twin.max(0) - torus_twin.min(0)).max()) / 2
    torus_centre = (torus_twin.min(0) + torus_twin.max(0)) / 2 @ UP["+y"] / unit_torus
    return [
        ForeignMesh("mug_cm_yup", "obj", "catalogue mug, centimetres, +y up", _placed(mug.vertices), mug.faces,
                    0.01, "+y", np.zeros(3)),
        ForeignMesh("bottle_mm_yup", "ply", "catalogue bottle, millimetres, +y up, ascii PLY",
                    _placed(bottle.vertices), bottle.faces, 0.001, "+y", np.array([40.0, 0.0, -25.0])),
        ForeignMesh("bar_inch_xup", "ply-binary", "24 cm rounded bar, inches, +x up, off-centre, binary PLY",
                    _placed(bar.vertices), bar.faces, 0.0254, "+x", np.array([3.0, -2.0, 5.0])),
        ForeignMesh("torus_unit2", "glb", "12 cm torus normalised to 2 units across, GLB (+y up)", torus_twin,
                    torus[1], unit_torus, "+y", -torus_centre, unit_known=False),
        ForeignMesh("blob_negz", "obj", "16 cm lumpy blob, metres, -z up, off-centre", blob_twin, blob[1], 1.0, "-z",
                    np.array([0.4, 0.3, -0.2])),
        ForeignMesh("hammer_mm", "glb", "catalogue hammer, millimetres, GLB (+y up), off-centre",
                    _placed(hammer.vertices), hammer.faces, 0.001, "+y", np.array([-120.0, 35.0, 60.0])),
    ]


def write(mesh, directory):
    """(raw file path, twin OBJ path) of ``mesh`` written in ``directory``."""
    raw, twin = os.path.join(directory, mesh.filename), os.path.join(directory, f"{mesh.name}_placed.obj")
    if mesh.fmt == "obj":
        write_obj(raw, mesh.raw, mesh.faces)
    elif mesh.fmt == "glb":
        write_glb(raw, mesh.raw, mesh.faces)
    else:
        write_ply(raw, mesh.raw, mesh.faces, binary=mesh.fmt == "ply-binary")
    write_obj(twin, mesh.twin, mesh.faces)
    return raw, twin


def write_ply(path, vertices, faces, binary=False):
    """PLY with float32 vertices and int32 triangle lists (ascii or binary little endian)."""
    v, f = np.asarray(vertices, dtype="<f4"), np.asarray(faces, dtype="<i4")
    head = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement vertex {len(v)}\n"
            "property float x\nproperty float y\nproperty float z\n"
            f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(path, "wb") as out:
        out.write(head.encode())
        if binary:
            out.write(v.tobytes())
            rows = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
            rows["n"], rows["i"] = 3, f
            out.write(rows.tobytes())
        else:
            out.write("".join("%.9g %.9g %.9g\n" % tuple(map(float, p)) for p in v).encode())
            out.write("".join(f"3 {a} {b} {c}\n" for a, b, c in f).encode())


def write_glb(path, vertices, faces):
    """A minimal binary glTF 2.0: one mesh of one triangle primitive, one buffer."""
    v, f = np.asarray(vertices, dtype="<f4"), np.asarray(faces, dtype="<u4")
    blob = v.tobytes() + f.tobytes()
    doc = {"asset": {"version": "2.0", "generator": "weights_tools/evaluate/foreign_meshes.py"},
           "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]}],
           "buffers": [{"byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": v.nbytes, "target": 34962},
                           {"buffer": 0, "byteOffset": v.nbytes, "byteLength": f.nbytes, "target": 34963}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
                          "min": v.min(0).tolist(), "max": v.max(0).tolist()},
                         {"bufferView": 1, "componentType": 5125, "count": f.size, "type": "SCALAR"}]}
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    with open(path, "wb") as out:
        out.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + len(blob)))
        out.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        out.write(struct.pack("<II", len(blob), 0x004E4942) + blob)


_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4", "uint": "<u4",
              "float": "<f4", "double": "<f8", "int8": "i1", "uint8": "u1", "int32": "<i4", "uint32": "<u4",
              "float32": "<f4", "float64": "<f8"}


def _read_ply(path):
    """Vertices and triangles of a PLY whose faces are triangles (ascii or binary little endian)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode().split("\n")
    binary = "format binary_little_endian 1.0" in head
    elements, current = [], None
    for line in head:
        words = line.split()
        if words[:1] == ["element"]:
            current = (words[1], int(words[2]), [])
            elements.append(current)
        elif words[:1] == ["property"]:
            current[2].append(words[1:])
    out, pos, tokens, tok = {}, end, None if binary else data[end:].split(), 0
    for name, count, props in elements:
        is_list = props[0][0] == "list"
        if binary:
            if is_list:
                dtype = np.dtype([("n", _PLY_TYPES[props[0][1]]), ("i", _PLY_TYPES[props[0][2]], (3,))])
            else:
                dtype = np.dtype([(p[1], _PLY_TYPES[p[0]]) for p in props])
            rows = np.frombuffer(data, dtype, count, pos)
            pos += dtype.itemsize * count
            counts, values = (rows["n"], rows["i"]) if is_list else (None, np.stack([rows[k] for k in "xyz"], 1))
        else:
            width = 4 if is_list else len(props)
            rows = np.array(tokens[tok:tok + width * count], dtype=np.float64).reshape(count, width)
            tok += width * count
            counts, values = (rows[:, 0], rows[:, 1:]) if is_list else (None, rows[:, :3])
        if counts is not None and (counts != 3).any():
            raise ValueError(f"{path}: only triangles are read")
        out[name] = values
    return out["vertex"].astype(np.float32), out["face"].astype(np.int64)


def _read_glb(path):
    """Vertices and triangles of a GLB's first mesh primitive (no node transforms)."""
    with open(path, "rb") as f:
        data = f.read()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + length])
    blob = data[20 + length + 8:]
    prim = doc["meshes"][0]["primitives"][0]

    def accessor(k):
        a = doc["accessors"][k]
        view = doc["bufferViews"][a["bufferView"]]
        dtype = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}[a["componentType"]]
        width = {"VEC3": 3, "SCALAR": 1}[a["type"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(blob, dtype, a["count"] * width, start).reshape(a["count"], width)
    return accessor(prim["attributes"]["POSITION"]).astype(np.float32), accessor(prim["indices"]).reshape(-1, 3)


def read_mesh(path):
    """(vertices [V, 3] float32, triangles [F, 3], top labels or None) of an OBJ, PLY or GLB
    (the layouts these writers produce, and an OBJ's "g top" group as convert.read_obj)."""
    ext = os.path.splitext(path)[1].lower()
    if ext == ".obj":
        return read_obj(path)
    vertices, faces = _read_ply(path) if ext == ".ply" else _read_glb(path)
    return vertices, faces.astype(np.int64), None
