"""Tests of weights_tools/t2h_gguf.py (stdlib unittest + numpy only).

Run:  /usr/bin/python3 weights_tools/tests/test_t2h_gguf.py
  or  /usr/bin/python3 -m unittest discover -s weights_tools/tests

Where a test checks the file layout it parses the bytes itself (struct + zlib) instead
of trusting the module's reader, so a writer bug and a matching reader bug cannot
cancel out.
"""

import hashlib
import math
import os
import struct
import subprocess
import sys
import tempfile
import unittest
import zlib
from pathlib import Path

import numpy as np

TOOLS = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(TOOLS))

import t2h_gguf as g  # noqa: E402

CHECKSUM_KEY = "text2hoi.checksum.crc32"


# ------------------------------------------------------------------ independent helpers

def gguf_str(s):
    b = s.encode("utf-8")
    return struct.pack("<Q", len(b)) + b


def after_string(data, s):
    """Offset just past the (unique) GGUF string `s` in `data`."""
    needle = gguf_str(s)
    at = data.find(needle)
    assert at >= 0 and data.find(needle, at + 1) < 0, f"{s!r} not found exactly once"
    return at + len(needle)


def checksum_offset(data):
    """Offset of the checksum's u32 value: after the key and its u32 type id (4)."""
    at = after_string(data, CHECKSUM_KEY)
    assert struct.unpack_from("<I", data, at)[0] == 4
    return at + 4


def crc_with_zeroed_checksum(data):
    at = checksum_offset(data)
    return zlib.crc32(bytes(data[:at]) + b"\0\0\0\0" + bytes(data[at + 4:]))


def patched(data, offset, new_bytes, fix_checksum=True):
    """`data` with `new_bytes` at `offset`; with a fresh checksum so that the reader
    gets past the checksum to the check under test."""
    out = bytearray(data)
    out[offset:offset + len(new_bytes)] = new_bytes
    if fix_checksum:
        at = checksum_offset(out)
        out[at:at + 4] = struct.pack("<I", crc_with_zeroed_checksum(out))
    return bytes(out)


def tensor_entry(data, name):
    """(offset of n_dims, dims, type id, offset of the relative-offset field, its value)."""
    at = after_string(data, name)
    (n_dims,) = struct.unpack_from("<I", data, at)
    dims = struct.unpack_from(f"<{n_dims}Q", data, at + 4)
    type_at = at + 4 + 8 * n_dims
    (type_id,) = struct.unpack_from("<I", data, type_at)
    (rel,) = struct.unpack_from("<Q", data, type_at + 4)
    return at, dims, type_id, type_at + 4, rel


def f32(x):
    return float(np.float32(x))


def ref_q8_0_block(values):
    """ggml's quantize_row_q8_0_ref for one block, written out element by element
    with numpy float32 scalars: amax, d = amax/127, id = 1/d, q = roundf(x*id)."""
    xs = [np.float32(v) for v in values]
    amax = np.float32(0)
    for v in xs:
        amax = max(amax, np.float32(abs(v)))
    d = np.float32(amax / np.float32(127))
    inv = np.float32(np.float32(1) / d) if d != 0 else np.float32(0)
    qs = []
    for v in xs:
        x0 = float(np.float32(v * inv))
        q = math.floor(abs(x0) + 0.5)  # exact in float64 for float32 inputs this small
        qs.append(int(math.copysign(q, x0)))
    return np.float16(d), qs


class TempDirTest(unittest.TestCase):
    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self._tmp.name)

    def tearDown(self):
        self._tmp.cleanup()

    def write(self, writer, name="t.t2h.gguf"):
        path = self.dir / name
        writer.write(path)
        return path.read_bytes()


def small_writer():
    w = g.Writer("test", "small")
    w.add_u32("test.count", 3)
    w.add_strings("test.words", ["w%d" % i for i in range(20)])
    w.add_tensor("a.f32", np.arange(15, dtype=np.float32).reshape(3, 5), "f32")
    w.add_tensor("b.f16", np.linspace(-1, 1, 6).reshape(2, 3), "f16")
    w.add_tensor("c.q8_0", np.sin(np.arange(128) * 0.1).reshape(2, 64), "q8_0")
    w.add_tensor("d.i32", np.array([0, -1, 2, -3], dtype=np.int32), "i32")
    return w


# ---------------------------------------------------------------------------- metadata

class MetadataRoundTrip(TempDirTest):
    SCALARS = [
        ("k.u8", 255, "u8"), ("k.u8z", 0, "u8"), ("k.i8", -128, "i8"),
        ("k.u16", 65535, "u16"), ("k.i16", -32768, "i16"),
        ("k.u32", 2**32 - 1, "u32"), ("k.i32", -2**31, "i32"),
        ("k.u64", 2**64 - 1, "u64"), ("k.i64", -2**63, "i64"),
        ("k.f32", 0.1, "f32"), ("k.f64", 0.1, "f64"),
        ("k.true", True, "bool"), ("k.false", False, "bool"),
        ("k.string", "héllo ✋ text2hoi", "string"), ("k.empty", "", "string"),
    ]

    def test_every_scalar_type(self):
        w = g.Writer("test", "scalars")
        for key, value, type_ in self.SCALARS:
            w.add(key, value, type_)
        f = g.read(self.write(w))
        for key, value, type_ in self.SCALARS:
            expected = f32(value) if type_ == "f32" else value
            self.assertEqual(f.metadata[key], (type_, expected), key)
            self.assertIs(type(f.value(key)), type(expected), key)

    def test_f32_and_f64_bits_in_file(self):
        w = g.Writer("test", "bits")
        w.add_f32("k.f32", 0.1)
        w.add("k.f64", 0.1, "f64")
        data = self.write(w)
        at = after_string(data, "k.f32")
        self.assertEqual(struct.unpack_from("<II", data, at), (6, 0x3DCCCCCD))
        at = after_string(data, "k.f64")
        self.assertEqual(struct.unpack_from("<IQ", data, at), (12, 0x3FB999999999999A))

    def test_every_array_type(self):
        arrays = {
            "u8": [0, 255], "i8": [-128, 127], "u16": [65535], "i16": [-32768, 1],
            "u32": [2**32 - 1, 0], "i32": [1, -2, 3], "f32": [0.5, -1.25, 0.1],
            "bool": [True, False, True], "string": ["a b", "</w>", "", "ü"],
            "u64": [2**64 - 1], "i64": [-2**63, 2**63 - 1], "f64": [0.1, -2.0],
        }
        w = g.Writer("test", "arrays")
        for elem, values in arrays.items():
            w.add_array("arr." + elem, values, elem)
        w.add_array("arr.empty", [], "i32")
        w.add_strings("arr.empty_strings", [])
        f = g.read(self.write(w))
        for elem, values in arrays.items():
            expected = [f32(v) for v in values] if elem == "f32" else values
            self.assertEqual(f.metadata["arr." + elem], (("array", elem), expected), elem)
        self.assertEqual(f.metadata["arr.empty"], (("array", "i32"), []))
        self.assertEqual(f.metadata["arr.empty_strings"], (("array", "string"), []))

    def test_convenience_adders(self):
        w = g.Writer("test", "conv")
        w.add_u32("c.u32", 7)
        w.add_i32("c.i32", -7)
        w.add_f32("c.f32", 1.5)
        w.add_bool("c.bool", True)
        w.add_string("c.str", "x")
        w.add_strings("c.strs", ["x", "y"])
        f = g.read(self.write(w))
        self.assertEqual([f.metadata[k] for k in
                          ("c.u32", "c.i32", "c.f32", "c.bool", "c.str", "c.strs")],
                         [("u32", 7), ("i32", -7), ("f32", 1.5), ("bool", True),
                          ("string", "x"), (("array", "string"), ["x", "y"])])

    def test_required_keys_then_user_keys_in_order(self):
        w = g.Writer("test.kind", "my model", tool="tools/x.py", tool_version="9")
        for key in ("z.last", "a.first", "m.middle"):
            w.add_u32(key, 1)
        w.set_command("x.py --flag")
        f = g.read(self.write(w))
        self.assertEqual(list(f.metadata), [
            "general.architecture", "general.alignment", "general.name",
            "text2hoi.format_version", "text2hoi.model_kind",
            "text2hoi.provenance.tool", "text2hoi.provenance.tool_version",
            "text2hoi.provenance.date", "text2hoi.provenance.sources",
            "text2hoi.provenance.command", CHECKSUM_KEY, "z.last", "a.first", "m.middle"])
        self.assertEqual(f.metadata["general.architecture"], ("string", "text2hoi"))
        self.assertEqual(f.metadata["general.alignment"], ("u32", 64))
        self.assertEqual(f.metadata["general.name"], ("string", "my model"))
        self.assertEqual(f.metadata["text2hoi.format_version"], ("u32", 1))
        self.assertEqual(f.metadata["text2hoi.model_kind"], ("string", "test.kind"))
        self.assertEqual(f.value("text2hoi.provenance.tool"), "tools/x.py")
        self.assertEqual(f.value("text2hoi.provenance.tool_version"), "9")
        self.assertEqual(f.value("text2hoi.provenance.command"), "x.py --flag")
        self.assertRegex(f.value("text2hoi.provenance.date"),
                         r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$")
        self.assertEqual(f.metadata["text2hoi.provenance.sources"],
                         (("array", "string"), []))

    def test_no_command_key_unless_set(self):
        f = g.read(self.write(g.Writer("test", "n")))
        self.assertNotIn("text2hoi.provenance.command", f.metadata)

    def test_add_source_records_sha256_and_basename(self):
        src = self.dir / "ckpt.pth"
        src.write_bytes(b"weights" * 1000)
        w = g.Writer("test", "src")
        w.add_source(src)
        f = g.read(self.write(w))
        digest = hashlib.sha256(b"weights" * 1000).hexdigest()
        self.assertEqual(f.value("text2hoi.provenance.sources"),
                         [f"sha256:{digest} ckpt.pth"])


# ----------------------------------------------------------------------------- tensors

class TensorRoundTrip(TempDirTest):
    def roundtrip(self, array, dtype, name="t"):
        w = g.Writer("test", "t")
        w.add_tensor(name, array, dtype)
        f = g.read(self.write(w))
        return f.tensors[name], f.raw(name), f.tensor(name)

    def test_f32_exact_bits_with_nan_inf_and_signed_zero(self):
        x = np.array([0.0, -0.0, 1.5, np.inf, -np.inf, np.nan, 1e-45, 3.4028235e38],
                     dtype=np.float32)
        info, raw, back = self.roundtrip(x, "f32")
        self.assertEqual((info.dtype, info.shape, info.nbytes), ("f32", (8,), 32))
        self.assertEqual(raw, x.astype("<f4").tobytes())
        self.assertEqual(back.dtype, np.float32)
        np.testing.assert_array_equal(back.view(np.uint32), x.view(np.uint32))

    def test_f16_exact_bits(self):
        x = np.array([1.0, -2.0, 65504.0, 2.0**-24, 0.1, np.inf], dtype=np.float32)
        _, raw, back = self.roundtrip(x, "f16")
        self.assertEqual(np.frombuffer(raw, "<u2").tolist(),
                         [0x3C00, 0xC000, 0x7BFF, 0x0001, 0x2E66, 0x7C00])
        self.assertEqual(back.dtype, np.float32)
        np.testing.assert_array_equal(back, x.astype(np.float16).astype(np.float32))

    def test_bf16_round_to_nearest_even(self):
        bits = np.array([
            0x3F800000,  # 1.0: exact
            0x3F808000,  # halfway, lower half even (0x3F80): stays
            0x3F818000,  # halfway, lower half odd (0x3F81): rounds up to 0x3F82
            0x3F808001,  # just above halfway: rounds up
            0x3F807FFF,  # just below halfway: rounds down
            0x3EAAAAAB,  # 1/3 -> 0x3EAB
            0xBF808000,  # negative halfway, even: stays 0xBF80
            0x7F800000,  # +inf
        ], dtype=np.uint32)
        _, raw, back = self.roundtrip(bits.view(np.float32), "bf16")
        expected = [0x3F80, 0x3F80, 0x3F82, 0x3F81, 0x3F80, 0x3EAB, 0xBF80, 0x7F80]
        self.assertEqual(np.frombuffer(raw, "<u2").tolist(), expected)
        np.testing.assert_array_equal(back.view(np.uint32),
                                      np.array(expected, np.uint32) << 16)

    def test_bf16_nan_stays_nan(self):
        # Plain rounding would turn 0x7F800001 into +inf and 0xFFFFFFFF into +0.
        nans = np.array([0x7FC00000, 0x7F800001, 0xFFFFFFFF], np.uint32).view(np.float32)
        _, raw, back = self.roundtrip(nans, "bf16")
        self.assertEqual(np.frombuffer(raw, "<u2").tolist(), [0x7FC0, 0x7FC0, 0xFFFF])
        self.assertTrue(np.isnan(back).all())

    def test_q8_0_hand_made_blocks(self):
        ties = [127.0, -63.5, 0.5, -0.5, 1.5, 2.5, -2.5, 0.0] + [0.25 * i for i in range(24)]
        # With amax 1, x * (1/d) and x / d round to different q for these values
        # (4 5 6 7 87 103 by ggml's x * id; 5 6 7 8 88 104 by division).
        near_half = np.array([0x3F800000, 0x3D112244, 0x3D3162C5, 0x3D51A346,
                              0x3D71E3C7, 0x3F3060C1, 0x3F50A142] + [0] * 25,
                             dtype=np.uint32).view(np.float32)
        rng = np.random.default_rng(1)
        blocks = [
            ties,                                     # d = 1: ties go away from zero
            [0.0] * 32,                               # d = 0: all q zero
            list(near_half),
            list(rng.uniform(-1, 1, 32)),             # d near 1/127
            list(rng.normal(0, 3e-3, 32)),            # small scale
            [-5.0] + list(rng.uniform(-1, 1, 31)),    # amax from a negative value
        ]
        x = np.array(blocks, dtype=np.float32).reshape(3, 64)  # two blocks per row
        info, raw, back = self.roundtrip(x, "q8_0")
        self.assertEqual((info.dtype, info.shape, info.nbytes), ("q8_0", (3, 64), 6 * 34))
        for i, values in enumerate(blocks):
            d, qs = ref_q8_0_block(values)
            block = raw[34 * i:34 * (i + 1)]
            self.assertEqual(block[:2], d.tobytes(), f"block {i} scale")
            self.assertEqual(list(np.frombuffer(block[2:], np.int8)), qs, f"block {i} q")
        self.assertEqual(list(np.frombuffer(raw[2:34], np.int8)[:8]),
                         [127, -64, 1, -1, 2, 3, -3, 0])
        self.assertEqual(raw[34:68], bytes(34))
        self.assertEqual(list(np.frombuffer(raw[70:77], np.int8)),
                         [127, 4, 5, 6, 7, 87, 103])
        self.assertEqual(list(np.frombuffer(raw[5 * 34 + 2:5 * 34 + 3], np.int8)), [-127])
        expected = np.array([float(ref_q8_0_block(b)[0]) * np.array(ref_q8_0_block(b)[1])
                             for b in blocks], dtype=np.float32).reshape(3, 64)
        np.testing.assert_array_equal(back, expected)

    def test_q8_0_error_within_half_step(self):
        x = np.random.default_rng(2).normal(0, 1, (3, 4, 96)).astype(np.float32)
        _, raw, back = self.roundtrip(x, "q8_0")
        blocks = x.reshape(-1, 32)
        d = np.abs(blocks).max(axis=1, keepdims=True) / np.float32(127)
        q = np.frombuffer(raw, g._Q8_0_BLOCK)["q"].astype(np.float64)
        err = np.abs(blocks - q * d)
        self.assertTrue(np.all(err <= d / 2 * (1 + 1e-5)), err.max() / d.max())
        self.assertEqual(back.shape, (3, 4, 96))
        # The decoded value uses the f16 scale, so allow for its rounding as well.
        d16 = d.astype(np.float16).astype(np.float64)
        self.assertTrue(np.all(np.abs(back.reshape(-1, 32) - blocks)
                               <= d / 2 * (1 + 1e-5) + 127 * np.abs(d16 - d)))

    def test_integer_dtypes_exact(self):
        for dtype, np_dtype in (("i8", np.int8), ("i16", np.int16),
                                ("i32", np.int32), ("i64", np.int64)):
            info = np.iinfo(np_dtype)
            x = np.array([[info.min, -1], [0, info.max]], dtype=np.int64)
            meta, raw, back = self.roundtrip(x, dtype)
            self.assertEqual(meta.dtype, dtype)
            self.assertEqual(raw, x.astype(np.dtype(np_dtype).newbyteorder("<")).tobytes(),
                             dtype)
            self.assertEqual(back.dtype, np.dtype(np_dtype), dtype)
            np.testing.assert_array_equal(back, x)

    def test_f64_exact(self):
        x = np.array([0.1, -1e300, np.nan, 5e-324])
        _, raw, back = self.roundtrip(x, "f64")
        self.assertEqual(raw, x.astype("<f8").tobytes())
        self.assertEqual(back.dtype, np.float64)
        np.testing.assert_array_equal(back.view(np.uint64), x.view(np.uint64))

    def test_shapes_one_to_four_dims(self):
        w = g.Writer("test", "shapes")
        shapes = [(7,), (1,), (3, 5), (2, 3, 4), (2, 1, 3, 2)]
        for i, shape in enumerate(shapes):
            w.add_tensor(f"s{i}", np.arange(math.prod(shape), dtype=np.float32)
                         .reshape(shape), "f32")
        f = g.read(self.write(w))
        for i, shape in enumerate(shapes):
            self.assertEqual(f.tensors[f"s{i}"].shape, shape)
            np.testing.assert_array_equal(
                f.tensor(f"s{i}"), np.arange(math.prod(shape)).reshape(shape))

    def test_non_contiguous_input_stored_in_c_order(self):
        x = np.arange(12, dtype=np.float32).reshape(3, 4).T  # Fortran-ordered view
        _, raw, back = self.roundtrip(x, "f32")
        self.assertEqual(raw, np.ascontiguousarray(x).tobytes())
        np.testing.assert_array_equal(back, x)


# ------------------------------------------------------------------------------ layout

class Layout(TempDirTest):
    def test_dims_reversed_in_raw_header(self):
        w = g.Writer("test", "dims")
        w.add_tensor("linear.weight", np.zeros((99, 1024), np.float32), "f32")
        w.add_tensor("cube", np.zeros((2, 3, 5), np.float16), "f16")
        w.add_tensor("q", np.zeros((3, 64), np.float32), "q8_0")
        data = self.write(w)
        self.assertEqual(tensor_entry(data, "linear.weight")[1:3], ((1024, 99), 0))
        self.assertEqual(tensor_entry(data, "cube")[1:3], ((5, 3, 2), 1))
        self.assertEqual(tensor_entry(data, "q")[1:3], ((64, 3), 8))
        self.assertEqual(g.read(data).tensors["cube"].shape, (2, 3, 5))

    def test_header_fields(self):
        data = self.write(small_writer())
        magic, version, n_tensors, n_kv = struct.unpack_from("<IIQQ", data)
        self.assertEqual(data[:4], b"GGUF")
        self.assertEqual((magic, version, n_tensors), (0x46554747, 3, 4))
        self.assertEqual(n_kv, 10 + 2)  # 10 written by the Writer (no command) + 2 user

    def test_every_offset_64_aligned_and_padding_zero(self):
        w = g.Writer("test", "align")
        sizes = [1, 3, 17, 64, 65, 7]
        for i, n in enumerate(sizes):
            w.add_tensor(f"t{i}", np.full(n, i + 1, np.float16), "f16")
        data = self.write(w)
        f = g.read(data)
        self.assertEqual(f.data_start % 64, 0)
        self.assertTrue(all(b == 0 for b in data[f.header_size:f.data_start]))
        end = f.data_start
        for i, n in enumerate(sizes):
            info = f.tensors[f"t{i}"]
            rel = tensor_entry(data, f"t{i}")[4]
            self.assertEqual(rel % 64, 0, info)
            self.assertEqual(info.offset, f.data_start + rel)
            self.assertEqual(info.offset % 64, 0, info)
            self.assertEqual(info.nbytes, 2 * n)
            self.assertEqual(data[end:info.offset], bytes(info.offset - end), "padding")
            end = info.offset + info.nbytes
        self.assertEqual(len(data) % 64, 0)
        self.assertEqual(data[end:], bytes(len(data) - end))

    def test_file_without_tensors(self):
        data = self.write(g.Writer("test", "empty"))
        f = g.read(data)
        self.assertEqual(len(f.tensors), 0)
        self.assertEqual(len(data), f.data_start)
        self.assertEqual(len(data) % 64, 0)


# ---------------------------------------------------------------------------- checksum

class Checksum(TempDirTest):
    def test_crc32_over_file_with_checksum_bytes_zeroed(self):
        data = self.write(small_writer())
        stored = struct.unpack_from("<I", data, checksum_offset(data))[0]
        self.assertEqual(stored, crc_with_zeroed_checksum(data))
        self.assertNotEqual(stored, 0)
        self.assertTrue(g.read(data).checksum_ok)

    def test_corrupted_byte_detected_anywhere(self):
        data = self.write(small_writer())
        f = g.read(data)
        places = {"tensor data": f.tensors["c.q8_0"].offset + 5,
                  "string value": after_string(data, "test.words") + 24,  # in 'w0'
                  "header padding": f.data_start - 1}
        for where, at in places.items():
            bad = patched(data, at, bytes([data[at] ^ 0x01]), fix_checksum=False)
            with self.assertRaisesRegex(g.FormatError, "checksum.*mismatch", msg=where):
                g.read(bad)
            self.assertFalse(g.read(bad, strict=False).checksum_ok, where)

    def test_every_truncation_rejected(self):
        data = self.write(small_writer())
        for n in range(len(data)):
            with self.assertRaises(g.FormatError, msg=f"prefix of {n} bytes"):
                g.read(data[:n])

    def test_truncated_into_tensor_data_names_tensor(self):
        data = self.write(small_writer())
        info = g.read(data).tensors["d.i32"]
        with self.assertRaisesRegex(g.FormatError, "d.i32.*past the end"):
            g.read(data[:info.offset + 4], strict=False)

    def test_short_file(self):
        with self.assertRaisesRegex(g.FormatError, "header runs past the end"):
            g.read(b"GGUF\x03\x00")


# -------------------------------------------------------------------------- atomicity

class AtomicWrite(TempDirTest):
    def test_failing_write_leaves_target_untouched(self):
        target = self.dir / "model.t2h.gguf"
        small_writer().write(target)
        before = target.read_bytes()
        for dtype, value in (("f16", 1e6), ("q8_0", np.nan), ("i8", 300)):
            w = small_writer()
            w.add_tensor("bad", np.full(32, value), dtype)  # encoded only at write()
            with self.assertRaisesRegex(ValueError, "'bad'", msg=dtype):
                w.write(target)
            self.assertEqual(target.read_bytes(), before, dtype)
            self.assertEqual(os.listdir(self.dir), ["model.t2h.gguf"], "temp file left")

    def test_failing_first_write_creates_nothing(self):
        w = g.Writer("test", "x")
        w.add_tensor("bad", np.array([1e39]), "f32")
        with self.assertRaisesRegex(ValueError, "'bad'.*out of range for f32"):
            w.write(self.dir / "new.t2h.gguf")
        self.assertEqual(os.listdir(self.dir), [])

    def test_successful_write_replaces_target(self):
        target = self.dir / "model.t2h.gguf"
        target.write_bytes(b"old contents")
        small_writer().write(str(target))
        self.assertEqual(len(g.read(target).tensors), 4)
        self.assertEqual(os.listdir(self.dir), ["model.t2h.gguf"])


# ------------------------------------------------------------------- writer refusals

class WriterRefuses(unittest.TestCase):
    def test_bad_metadata(self):
        w = g.Writer("test", "x")
        w.add_u32("k", 1)
        cases = [
            (("k", 2, "u32"), ValueError, "duplicate metadata key 'k'"),
            (("general.name", "x", "string"), ValueError, "written by the Writer"),
            ((CHECKSUM_KEY, 0, "u32"), ValueError, "written by the Writer"),
            (("text2hoi.provenance.date", "x", "string"), ValueError, "written by"),
            (("text2hoi.provenance.sources", [], ("array", "string")), ValueError,
             "written by"),
            (("", 1, "u32"), ValueError, "non-empty"),
            (("a", 1, "u128"), ValueError, "unknown metadata type"),
            (("a", [1], ("array", "array")), ValueError, "nested"),
            (("a", [[1]], "array"), ValueError, "unknown metadata type"),
            (("a", 256, "u8"), ValueError, r"256 is out of range for u8"),
            (("a", -1, "u32"), ValueError, "out of range"),
            (("a", 2**63, "i64"), ValueError, "out of range"),
            (("a", 1.5, "i32"), TypeError, "must be an integer"),
            (("a", True, "i32"), TypeError, "got bool"),
            (("a", 1, "bool"), TypeError, "must be bool"),
            (("a", 1e39, "f32"), ValueError, "out of range for f32"),
            (("a", "1", "f32"), TypeError, "must be a number"),
            (("a", b"x", "string"), TypeError, "must be str"),
            (("a", "abc", ("array", "string")), TypeError, "must be a sequence"),
            (("a", [1, 300], ("array", "u8")), ValueError, r"a\[1\]: 300"),
        ]
        for args, exc, message in cases:
            with self.assertRaisesRegex(exc, message, msg=repr(args)):
                w.add(*args)
        self.assertEqual(list(w._metadata), ["k"], "a refused key was recorded")

    def test_bad_tensors(self):
        w = g.Writer("test", "x")
        w.add_tensor("t", np.zeros(4, np.float32), "f32")
        cases = [
            (("t", np.zeros(4), "f32"), ValueError, "duplicate tensor name 't'"),
            (("u", np.zeros((1, 1, 1, 1, 2)), "f32"), ValueError, "5 dimensions"),
            (("u", np.float32(1), "f32"), ValueError, r"0 dimensions.*\(1,\)"),
            (("u", np.zeros((3, 0)), "f32"), ValueError, "zero dimension"),
            (("u", np.zeros(4), "f8"), ValueError, "unknown dtype 'f8'"),
            (("u", np.zeros((2, 48)), "q8_0"), ValueError, "multiple of 32"),
            (("u", np.zeros(4), "i32"), TypeError, "float64 array as i32"),
            (("u", np.zeros(4, bool), "f32"), TypeError, "bool array as f32"),
            (("", np.zeros(4), "f32"), ValueError, "non-empty"),
        ]
        for args, exc, message in cases:
            with self.assertRaisesRegex(exc, message, msg=repr(args[::2])):
                w.add_tensor(*args)
        self.assertEqual(list(w._tensors), ["t"])

    def test_bad_constructor_arguments(self):
        with self.assertRaisesRegex(ValueError, "model_kind"):
            g.Writer("", "x")
        with self.assertRaisesRegex(ValueError, "name"):
            g.Writer("test", None)

    def test_values_that_cannot_be_encoded(self):
        cases = [
            ("f16", np.array([70000.0]), "out of range for f16"),
            ("bf16", np.array([3.4028235e38], np.float32), "out of range for bf16"),
            ("q8_0", np.array([np.inf] + [0.0] * 31), "NaN or Inf"),
            ("q8_0", np.array([1e7] + [0.0] * 31, np.float32), "scale overflow"),
            ("i16", np.array([-40000]), "do not fit i16"),
            ("i64", np.array([2**63], np.uint64), "do not fit i64"),
        ]
        with tempfile.TemporaryDirectory() as tmp:
            for dtype, x, message in cases:
                w = g.Writer("test", "x")
                w.add_tensor("bad", x, dtype)
                with self.assertRaisesRegex(ValueError, "'bad'.*" + message, msg=dtype):
                    w.write(os.path.join(tmp, "x.gguf"))


# ------------------------------------------------------------------- reader rejections

class ReaderRejects(TempDirTest):
    def setUp(self):
        super().setUp()
        w = small_writer()
        w.add_u32("test.aa", 1)
        w.add_u32("test.ab", 2)
        w.add_array("test.ints", [1, 2], "i32")
        w.add_bool("test.flag", True)
        w.add_tensor("e.f32", np.zeros(16, np.float32), "f32")
        self.data = self.write(w)
        g.read(self.data)  # the unpatched file is valid

    def assertRejected(self, data, message, strict=True):
        with self.assertRaisesRegex(g.FormatError, message):
            g.read(data, strict=strict)

    def value_at(self, key):
        return after_string(self.data, key) + 4  # past the u32 type id

    def type_at(self, key):
        return after_string(self.data, key)

    def test_magic_and_version(self):
        self.assertRejected(patched(self.data, 0, b"GGUG"), "magic is 0x47554747")
        self.assertRejected(patched(self.data, 4, struct.pack("<I", 2)),
                            "GGUF version is 2, expected 3")

    def test_counts_that_cannot_fit(self):
        self.assertRejected(patched(self.data, 8, struct.pack("<Q", 2**40)),
                            "tensor_count 1099511627776 cannot fit")
        self.assertRejected(patched(self.data, 16, struct.pack("<Q", 2**40)),
                            "metadata_kv_count 1099511627776 cannot fit")
        at = self.value_at("test.ints") + 4
        self.assertRejected(patched(self.data, at, struct.pack("<Q", 2**60)),
                            "'test.ints': array count 1152921504606846976 cannot fit")

    def test_string_past_end(self):
        at = after_string(self.data, "general.name") + 4  # length of the name's value
        self.assertRejected(patched(self.data, at, struct.pack("<Q", 2**50)),
                            "'general.name' runs past the end")

    def test_unknown_types_and_nested_arrays(self):
        self.assertRejected(patched(self.data, self.type_at("test.aa"),
                                    struct.pack("<I", 13)),
                            "'test.aa': unknown value type 13")
        self.assertRejected(patched(self.data, self.value_at("test.ints"),
                                    struct.pack("<I", 9)),
                            "'test.ints': arrays of arrays")
        self.assertRejected(patched(self.data, self.value_at("test.ints"),
                                    struct.pack("<I", 99)),
                            "'test.ints': unknown array element type 99")
        type_at = tensor_entry(self.data, "e.f32")[3] - 4
        self.assertRejected(patched(self.data, type_at, struct.pack("<I", 2)),
                            "'e.f32': unknown tensor type 2")

    def test_bad_bool_and_utf8(self):
        self.assertRejected(patched(self.data, self.value_at("test.flag"), b"\x02"),
                            "bool byte is 2")
        at = after_string(self.data, "general.name") + 4 + 8
        self.assertRejected(patched(self.data, at, b"\xff"), "not valid UTF-8")

    def test_duplicates(self):
        at = after_string(self.data, "test.ab") - 1
        self.assertRejected(patched(self.data, at, b"a"), "duplicate metadata key 'test.aa'")
        at = after_string(self.data, "e.f32") - 5
        self.assertRejected(patched(self.data, at, b"a"), "duplicate tensor name 'a.f32'")

    def test_required_keys(self):
        at = after_string(self.data, "general.name") - 4
        self.assertRejected(patched(self.data, at, b"nbme"),
                            "required metadata key 'general.name' is missing")
        self.assertRejected(patched(self.data, self.type_at("text2hoi.format_version"),
                                    struct.pack("<I", 5)),
                            "'text2hoi.format_version' has type i32, expected u32")
        at = self.value_at("general.architecture") + 8
        self.assertRejected(patched(self.data, at, b"T"),
                            "general.architecture is 'T.*expected 'text2hoi'")
        self.assertRejected(patched(self.data, self.value_at("general.alignment"),
                                    struct.pack("<I", 32)),
                            "general.alignment is 32, expected 64")
        self.assertRejected(patched(self.data, self.value_at("general.alignment"),
                                    struct.pack("<I", 48)),
                            "power of two", strict=False)
        self.assertRejected(patched(self.data, self.value_at("text2hoi.format_version"),
                                    struct.pack("<I", 2)),
                            "format_version is 2, newer than this reader's 1")

    def test_version_and_alignment_pass_non_strict(self):
        bad = patched(self.data, self.value_at("text2hoi.format_version"),
                      struct.pack("<I", 2))
        self.assertEqual(g.read(bad, strict=False).value("text2hoi.format_version"), 2)

    def test_dims(self):
        n_dims_at = tensor_entry(self.data, "a.f32")[0]
        self.assertRejected(patched(self.data, n_dims_at, struct.pack("<I", 5)),
                            "'a.f32': n_dims is 5")
        self.assertRejected(patched(self.data, n_dims_at, struct.pack("<I", 0)),
                            "'a.f32': n_dims is 0")
        self.assertRejected(patched(self.data, n_dims_at + 4, struct.pack("<Q", 0)),
                            r"'a.f32': GGUF dims \[0, 3\] contain a zero")
        self.assertRejected(patched(self.data, n_dims_at + 4, struct.pack("<Q", 2**62)),
                            "'a.f32'.*past the end")
        q_at = tensor_entry(self.data, "c.q8_0")[0]
        self.assertRejected(patched(self.data, q_at + 4, struct.pack("<Q", 48)),
                            "'c.q8_0': q8_0 rows of 48 elements are not a multiple of 32")

    def test_offsets(self):
        rel_at, rel = tensor_entry(self.data, "e.f32")[3:]
        self.assertRejected(patched(self.data, rel_at, struct.pack("<Q", rel + 8)),
                            "'e.f32': offset .* not a multiple of 64")
        self.assertRejected(patched(self.data, rel_at, struct.pack("<Q", 0)),
                            "tensor 'a.f32' .* overlaps tensor 'e.f32'")
        self.assertRejected(patched(self.data, rel_at, struct.pack("<Q", 2**40)),
                            "'e.f32': data .* runs past the end")


# ----------------------------------------------------------------------------- the CLI

class InspectCli(TempDirTest):
    def inspect(self, path):
        return subprocess.run([sys.executable, str(TOOLS / "t2h_gguf.py"), "inspect",
                               str(path)], capture_output=True, text=True)

    def test_prints_metadata_and_tensor_table(self):
        small_writer().write(self.dir / "m.gguf")
        r = self.inspect(self.dir / "m.gguf")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("general.architecture", r.stdout)
        self.assertRegex(r.stdout, r"test\.words +array\[string\] +\['w0', .*'w7', \.\.\.\]"
                                   r" \(20 items\)")
        self.assertNotIn("'w8'", r.stdout)
        self.assertRegex(r.stdout, r"c\.q8_0 +q8_0 +\(2, 64\) +\d+ +136")
        self.assertIn("valid text2hoi file", r.stdout)

    def test_reports_invalid_file(self):
        data = bytearray(self.write(small_writer(), "m.gguf"))
        data[-1] ^= 0xFF
        (self.dir / "m.gguf").write_bytes(data)
        r = self.inspect(self.dir / "m.gguf")
        self.assertEqual(r.returncode, 1)
        self.assertIn("c.q8_0", r.stdout)
        self.assertIn("checksum.crc32 mismatch", r.stdout)

    def test_reports_unparseable_file(self):
        (self.dir / "junk").write_bytes(b"not a gguf file at all, no")
        r = self.inspect(self.dir / "junk")
        self.assertEqual(r.returncode, 1)
        self.assertIn("magic", r.stderr)


class Amend(TempDirTest):
    def test_metadata_added_and_replaced_tensor_bytes_kept(self):
        data = self.write(small_writer())
        src = self.dir / "t.t2h.gguf"
        out = self.dir / "amended.t2h.gguf"
        before = g.read(src)
        after = g.amend(src, out, {"test.count": ("u32", 7), "test.new": (("array", "f32"), [0.0, -0.4, 0.44])})
        self.assertTrue(after.checksum_ok)
        self.assertEqual(after.value("test.count"), 7)
        self.assertEqual(after.value("test.new"), [0.0, np.float32(-0.4).item(), np.float32(0.44).item()])
        self.assertEqual(list(after.tensors), list(before.tensors))
        for name in before.tensors:
            self.assertEqual(after.raw(name), before.raw(name), name)
        self.assertEqual(after.value("text2hoi.provenance.date"), before.value("text2hoi.provenance.date"))
        self.assertEqual(src.read_bytes(), data, "the source is left as it was")

    def test_in_place_and_owned_keys_refused(self):
        self.write(small_writer())
        src = self.dir / "t.t2h.gguf"
        g.amend(src, src, {"test.flag": ("bool", True)})
        self.assertTrue(g.read(src).value("test.flag"))
        with self.assertRaises(ValueError):
            g.amend(src, self.dir / "never.t2h.gguf", {"general.name": ("string", "x")})
        self.assertFalse((self.dir / "never.t2h.gguf").exists())

    def test_command_line(self):
        self.write(small_writer())
        src, out = self.dir / "t.t2h.gguf", self.dir / "cli.t2h.gguf"
        subprocess.run([sys.executable, str(TOOLS / "t2h_gguf.py"), "amend", str(src), str(out), "--string", "test.origin=base",
                        "--f32", "test.height=0.5"], check=True)
        f = g.read(out)
        self.assertEqual((f.value("test.origin"), f.value("test.height")), ("base", 0.5))


if __name__ == "__main__":
    unittest.main()
