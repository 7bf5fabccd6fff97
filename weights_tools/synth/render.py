"""A tiny software rasteriser for looking at generated interactions (numpy + zlib only).

    img = render([(verts, faces, (0.8, 0.6, 0.5))], eye=(0.3, -0.5, 0.4), target=(0, 0, 0.05))
    write_png("frame.png", tile([img, img2], columns=2))

Perspective or orthographic camera, z-buffer, smooth shading from a light at the camera
plus ambient. Triangles are filled by testing the pixels of their bounding box (a Python
loop over triangles: fine for a few frames of ~10k triangles). One rasteriser for every
picture the tools draw (open_hand/render_open_hand.py uses it too).
"""

import struct
import zlib

import numpy as np

__all__ = ["render", "write_png", "tile", "label", "interaction_frames", "sequence_frames"]


def _look_at(eye, target, up):
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    return np.stack([r, u, -f])  # rows: camera x, y, z (looking along -z)


_LIGHT = np.array([0.3, 0.6, 0.75]) / np.linalg.norm([0.3, 0.6, 0.75])  # camera frame: above, right, front


def render(meshes, eye, target, up=(0, 0, 1), fov_deg=40.0, size=(400, 400), background=(1.0, 1.0, 1.0), extent=None):
    """RGB uint8 image [H, W, 3] of ``meshes``: (vertices [V,3], faces [F,3], rgb) tuples.

    Perspective with ``fov_deg``, or orthographic when ``extent`` (half the image height,
    in scene units) is given. Smooth shading: area-weighted vertex normals interpolated
    per pixel, a light above and beside the camera (diffuse + a little specular) plus ambient."""
    w, h = size
    rot = _look_at(eye, target, up)
    eye = np.asarray(eye, float)
    focal = 0.5 * h / np.tan(np.radians(fov_deg) / 2)
    color = np.empty((h, w, 3))
    color[:] = background
    depth = np.full((h, w), np.inf)
    for verts, faces, rgb in meshes:
        verts, faces = np.asarray(verts, float), np.asarray(faces, np.int64)
        cam = (verts - eye) @ rot.T
        z = -cam[:, 2]
        if extent is None:
            px = np.stack([w / 2 + focal * cam[:, 0] / z, h / 2 - focal * cam[:, 1] / z], 1)
        else:
            scale = 0.5 * h / extent
            px = np.stack([w / 2 + scale * cam[:, 0], h / 2 - scale * cam[:, 1]], 1)
        tri = cam[faces]
        normals = np.zeros_like(cam)
        face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        for k in range(3):
            np.add.at(normals, faces[:, k], face_n)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-20)
        rgb = np.asarray(rgb, float)
        for t in np.flatnonzero((z[faces] > 1e-3).all(1)):
            a, b, c = px[faces[t]]
            x0, x1 = int(max(0, np.floor(min(a[0], b[0], c[0])))), int(min(w - 1, np.ceil(max(a[0], b[0], c[0]))))
            y0, y1 = int(max(0, np.floor(min(a[1], b[1], c[1])))), int(min(h - 1, np.ceil(max(a[1], b[1], c[1]))))
            if x0 > x1 or y0 > y1:
                continue
            area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
            if abs(area) < 1e-12:
                continue
            xs, ys = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
            w0 = ((b[0] - xs) * (c[1] - ys) - (b[1] - ys) * (c[0] - xs)) / area
            w1 = ((c[0] - xs) * (a[1] - ys) - (c[1] - ys) * (a[0] - xs)) / area
            w2 = 1 - w0 - w1
            inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
            if not inside.any():
                continue
            zt = z[faces[t]]
            zz = 1.0 / (w0 / zt[0] + w1 / zt[1] + w2 / zt[2]) if extent is None else w0 * zt[0] + w1 * zt[1] + w2 * zt[2]
            sub = depth[y0:y1 + 1, x0:x1 + 1]
            hit = inside & (zz < sub)
            sub[hit] = zz[hit]
            nt = normals[faces[t]]
            n = w0[..., None] * nt[0] + w1[..., None] * nt[1] + w2[..., None] * nt[2]
            n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-20)
            diffuse = np.abs(n @ _LIGHT)  # two-sided: open meshes show their inside lit too
            facing = np.abs(n[..., 2])    # the camera looks along -z
            shade = rgb * (0.3 + 0.7 * diffuse[..., None]) + 0.12 * facing[..., None] ** 30
            color[y0:y1 + 1, x0:x1 + 1][hit] = shade[hit]
    return (np.clip(color, 0, 1) * 255).astype(np.uint8)


_FONT = {  # 3x5 glyphs, rows top to bottom
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111", "3": "111001111001111",
    "4": "101101111001001", "5": "111100111001111", "6": "111100111101111", "7": "111001001001001",
    "8": "111101111101111", "9": "111101111001111", " ": "000000000000000", ".": "000000000000010",
    "-": "000000111000000", "_": "000000000000111", ":": "000010000010000", "/": "001001010100100",
}
for _ch, _rows in {"A": "010101111101101", "B": "110101110101110", "C": "011100100100011", "D": "110101101101110",
                   "E": "111100110100111", "F": "111100110100100", "G": "011100101101011", "H": "101101111101101",
                   "I": "111010010010111", "J": "001001001101010", "K": "101101110101101", "L": "100100100100111",
                   "M": "101111111101101", "N": "110101101101101", "O": "010101101101010", "P": "110101110100100",
                   "Q": "010101101110011", "R": "110101110101101", "S": "011100010001110", "T": "111010010010010",
                   "U": "101101101101111", "V": "101101101101010", "W": "101101111111101", "X": "101101010101101",
                   "Y": "101101010010010", "Z": "111001010100111"}.items():
    _FONT[_ch] = _rows


def label(img, text, scale=2, at=(4, 4)):
    """Draw ``text`` (upper-cased; digits, letters, a few marks) onto ``img`` in black."""
    x, y = at
    for ch in text.upper():
        rows = _FONT.get(ch, _FONT[" "])
        for k, bit in enumerate(rows):
            if bit == "1":
                r, c = divmod(k, 3)
                img[y + r * scale:y + (r + 1) * scale, x + c * scale:x + (c + 1) * scale] = 0
        x += 4 * scale
    return img


def tile(images, columns):
    """Images of one size in a grid, ``columns`` wide (white padding)."""
    h, w, _ = images[0].shape
    rows = (len(images) + columns - 1) // columns
    out = np.full((rows * h, columns * w, 3), 255, np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, columns)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = im
    return out


def write_png(path, img):
    """Write an RGB uint8 image as PNG."""
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def _rot6d_to_rotmat(x):
    import torch
    from reference.refiner import rot6d_to_rotmat
    return rot6d_to_rotmat(torch.as_tensor(np.asarray(x, dtype=np.float64))).numpy()


def interaction_frames(mesh, x_obj, x_hands, hands, frames=6, size=(240, 240), follow=True, rotation="direct", view=None):
    """Images of ``frames`` evenly spaced frames of an interaction on a table: the object
    ``mesh`` = (vertices, faces, top-part labels) posed by x_obj [L, 9 | 10] (p' = R p + t,
    or R^T with rotation "transpose"; the top part first turned by the angle), hands
    {side: x [L, 99]} posed by ``hands`` (hand.load_hands()). Frame numbers drawn in. The
    camera follows the object, or with follow=False looks at ``view`` = (centre, scale) (the
    default: the table in front of the person, scale 1), from the same direction."""
    verts, faces, part = mesh
    x_obj = np.asarray(x_obj, dtype=np.float64)
    length = len(x_obj)
    obj_rot = _rot6d_to_rotmat(x_obj[:, 3:9])
    if rotation == "transpose":
        obj_rot = np.swapaxes(obj_rot, 1, 2)
    table = (np.array([[-0.4, -0.5, -0.001], [0.4, -0.5, -0.001], [0.4, 0.45, -0.001], [-0.4, 0.45, -0.001]]),
             np.array([[0, 1, 2], [0, 2, 3]]), (0.85, 0.85, 0.8))
    out = []
    for f in np.linspace(0, length - 1, frames).astype(int):
        v = np.asarray(verts, dtype=np.float64)
        if part is not None and np.any(part) and x_obj.shape[1] > 9:
            c, s = np.cos(x_obj[f, 9]), np.sin(x_obj[f, 9])
            lid = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
            v = v.copy()
            v[part == 1] = v[part == 1] @ lid.T
        meshes = [(v @ obj_rot[f].T + x_obj[f, :3], faces, (0.55, 0.7, 0.9)), table]
        for side, rgb in (("right", (0.9, 0.7, 0.6)), ("left", (0.85, 0.75, 0.5))):
            if side not in x_hands:
                continue
            x = np.asarray(x_hands[side], dtype=np.float64)
            h = hands[side]
            rot = _rot6d_to_rotmat(x[f, 3:].reshape(16, 6))
            hv, _ = h.forward(rot[None], (x[f, :3] + h.joints[0])[None])
            meshes.append((hv[0], h.faces, rgb))
        centre, scale = (x_obj[f, :3] * 0.6 + np.array([0.0, -0.1, 0.06]), 1.0) if follow else \
            view if view is not None else (np.array([0.0, -0.05, 0.12]), 1.0)
        img = render(meshes, eye=centre + scale * np.array([0.34, -0.46, 0.30]), target=centre, size=size)
        label(img, f"{f}")
        out.append(img)
    return out


def sequence_frames(data, i, hands, frames=6, size=(240, 240), follow=True):
    """interaction_frames of sequence ``i`` of a loaded split (synth.dataset.Dataset)."""
    mesh = data.object_mesh(int(data.a["object_index"][i]))
    x_hands = {side: data.frames(i, key) for side, key in (("right", "x_rhand"), ("left", "x_lhand"))}
    return interaction_frames(mesh, data.frames(i, "x_obj"), {s: x for s, x in x_hands.items() if x is not None}, hands,
                              frames, size, follow)
