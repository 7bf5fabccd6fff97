"""Writer and reader of text2hoi weight files (GGUF v3), numpy only.

The binding spec is weights_tools/FORMAT.md. This module speaks PyTorch (C) order for
shapes everywhere; the reversal to GGUF's innermost-first dims happens only in
`Writer.write` and `read`.

Writing::

    w = Writer(model_kind="release.grab", name="text2hoi GRAB")
    w.add_u32("text2hoi.texthom.d_model", 512)
    w.add_strings("tokenizer.ggml.tokens", tokens)
    w.add_source("checkpoints/texthom.pth")   # sha256 into provenance.sources
    w.set_command(" ".join(sys.argv))
    w.add_tensor("texthom.proj.weight", weight, "f16")
    w.write("model.t2h.gguf")                 # atomic: temp file + os.replace

    Writer(model_kind, name, tool="weights_tools/t2h_gguf.py", tool_version="1")
    .add(key, value, type)       type: "u8" "i8" "u16" "i16" "u32" "i32" "f32" "bool"
                                 "string" "u64" "i64" "f64" or ("array", elem_type)
    .add_u32 / add_i32 / add_f32 / add_bool / add_string(key, value)
    .add_strings(key, values)    .add_array(key, values, elem_type)
    .add_source(path)            .set_command(command)
    .add_tensor(name, array, dtype)   dtype: "f32" "f16" "bf16" "q8_0" "i8" "i16"
                                      "i32" "i64" "f64"
    .write(path)

Metadata values are checked and encoded when added. Tensor arrays are only checked for
shape and kind when added and are encoded when `write` runs, so they must not be
modified in between; a value that cannot be encoded (a finite value that overflows
f16/bf16, a non-finite value in q8_0, an integer out of range) makes `write` raise
ValueError naming the tensor, and the target file is left as it was.

Reading::

    f = read("model.t2h.gguf")          # strict: FormatError unless FORMAT.md-valid
    f.version, f.alignment, f.data_start, f.header_size, f.file_size
    f.metadata["general.name"]          # -> ("string", "text2hoi GRAB")
    f.value("general.name")             # -> "text2hoi GRAB"
    f.tensors["texthom.proj.weight"]    # -> TensorInfo(name, dtype, shape, offset, nbytes)
    f.raw(name) -> bytes;  f.tensor(name) -> np.ndarray
    f.checksum_ok                       # None when the file has no checksum key
    read(path_or_bytes, strict=False)   # GGUF structure only; then f.validate()

Command line::

    /usr/bin/python3 weights_tools/t2h_gguf.py inspect FILE
    /usr/bin/python3 weights_tools/t2h_gguf.py amend FILE OUT --string KEY=VALUE --f32 KEY=VALUE
"""

import argparse
import datetime
import hashlib
import math
import operator
import os
import struct
import sys
import uuid
import zlib
from collections import OrderedDict, namedtuple

import numpy as np

__all__ = ["Writer", "read", "GGUFFile", "TensorInfo", "FormatError",
           "FORMAT_VERSION", "ALIGNMENT", "META_TYPES", "TENSOR_TYPES"]

GGUF_MAGIC = 0x46554747  # b"GGUF" read as a little-endian u32
GGUF_VERSION = 3
ALIGNMENT = 64
FORMAT_VERSION = 1
ARCHITECTURE = "text2hoi"
GGUF_DEFAULT_ALIGNMENT = 32  # for GGUF files without general.alignment

CHECKSUM_KEY = "text2hoi.checksum.crc32"
PROVENANCE = "text2hoi.provenance."

META_TYPES = OrderedDict([
    ("u8", 0), ("i8", 1), ("u16", 2), ("i16", 3), ("u32", 4), ("i32", 5), ("f32", 6),
    ("bool", 7), ("string", 8), ("array", 9), ("u64", 10), ("i64", 11), ("f64", 12),
])
_META_NAMES = {v: k for k, v in META_TYPES.items()}
_META_STRUCT = {"u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i",
                "f32": "f", "bool": "B", "u64": "Q", "i64": "q", "f64": "d"}
_META_INT_RANGE = {"u8": (0, 2**8 - 1), "i8": (-2**7, 2**7 - 1),
                   "u16": (0, 2**16 - 1), "i16": (-2**15, 2**15 - 1),
                   "u32": (0, 2**32 - 1), "i32": (-2**31, 2**31 - 1),
                   "u64": (0, 2**64 - 1), "i64": (-2**63, 2**63 - 1)}

QK8_0 = 32
_Q8_0_BLOCK = np.dtype([("d", "<f2"), ("q", "i1", (QK8_0,))])  # 34 bytes, packed
# name -> (GGML type id, numpy storage dtype of one element or block)
TENSOR_TYPES = OrderedDict([
    ("f32", (0, np.dtype("<f4"))), ("f16", (1, np.dtype("<f2"))),
    ("q8_0", (8, _Q8_0_BLOCK)), ("i8", (24, np.dtype("i1"))),
    ("i16", (25, np.dtype("<i2"))), ("i32", (26, np.dtype("<i4"))),
    ("i64", (27, np.dtype("<i8"))), ("f64", (28, np.dtype("<f8"))),
    ("bf16", (30, np.dtype("<u2"))),
])
_TENSOR_NAMES = {ggml_id: name for name, (ggml_id, _) in TENSOR_TYPES.items()}
_FLOAT_TENSOR_TYPES = ("f32", "f16", "bf16", "q8_0", "f64")
MAX_DIMS = 4

# Keys the Writer fills in itself, in the order it writes them.
_OWNED_KEYS = ("general.architecture", "general.alignment", "general.name",
               "text2hoi.format_version", "text2hoi.model_kind",
               PROVENANCE + "tool", PROVENANCE + "tool_version", PROVENANCE + "date",
               PROVENANCE + "sources", PROVENANCE + "command", CHECKSUM_KEY)

# Required keys and their types (FORMAT.md, "Required metadata"); provenance keys are
# optional for a reader but must have these types when present.
_REQUIRED_KEYS = {"general.architecture": "string", "general.alignment": "u32",
                  "general.name": "string", "text2hoi.format_version": "u32",
                  CHECKSUM_KEY: "u32", "text2hoi.model_kind": "string"}
_PROVENANCE_TYPES = {PROVENANCE + "tool": "string", PROVENANCE + "tool_version": "string",
                     PROVENANCE + "date": "string",
                     PROVENANCE + "sources": ("array", "string"),
                     PROVENANCE + "command": "string"}


class FormatError(ValueError):
    """A file that is not valid GGUF v3, or not a valid text2hoi file in strict mode."""


TensorInfo = namedtuple("TensorInfo", "name dtype shape offset nbytes")
TensorInfo.__doc__ = """One tensor table entry: dtype is a TENSOR_TYPES name, shape is in
PyTorch order, offset is absolute in the file and nbytes is the stored size."""


def _align(n, alignment):
    return (n + alignment - 1) // alignment * alignment


def _tensor_nbytes(dtype, shape):
    numel = math.prod(shape)
    if dtype == "q8_0":
        return numel // QK8_0 * _Q8_0_BLOCK.itemsize
    return numel * TENSOR_TYPES[dtype][1].itemsize


def _gguf_string(s):
    b = s.encode("utf-8")
    return struct.pack("<Q", len(b)) + b


# ---------------------------------------------------------------------------- encoding

def _round_half_away(x):
    """C roundf on a float32 array; exact because |x| - floor(|x|) is exact in float32."""
    a = np.abs(x)
    r = np.floor(a)
    r += (a - r) >= np.float32(0.5)
    return np.copysign(r, x)


def quantize_q8_0(x):
    """Q8_0 blocks of float32 `x` (last dim a multiple of 32), as ggml's
    quantize_row_q8_0_ref: d = amax/127, id = 1/d, q = roundf(x*id), all in float32,
    d stored as f16. Returns a structured array of _Q8_0_BLOCK."""
    blocks = np.ascontiguousarray(x, dtype=np.float32).reshape(-1, QK8_0)
    d = np.abs(blocks).max(axis=1) / np.float32(127)
    inv = np.divide(np.float32(1), d, out=np.zeros_like(d), where=d != 0)
    q = _round_half_away(blocks * inv[:, None])
    out = np.empty(len(blocks), dtype=_Q8_0_BLOCK)
    out["d"] = d.astype(np.float16)
    out["q"] = np.clip(q, -127, 127).astype(np.int8)
    return out


def f32_to_bf16_bits(x):
    """bfloat16 bits of float32 `x`, rounded to nearest even; NaN stays a (quiet) NaN."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    u = x.view(np.uint32).astype(np.uint64)
    rounded = (u + 0x7FFF + ((u >> 16) & 1)) >> 16
    return np.where(np.isnan(x), (u >> 16) | 0x40, rounded).astype("<u2")


def _check_no_overflow(name, dtype, src, out):
    """Refuse finite values that became +-inf when narrowed to `dtype`."""
    bad = np.isfinite(src) & ~np.isfinite(out)
    if bad.any():
        value = src[bad].flat[0]
        raise ValueError(f"tensor {name!r}: value {value!r} is out of range for {dtype}")


def _encode_tensor(name, array, dtype):
    """Stored bytes of `array` as `dtype` (checks values; shape was checked on add)."""
    if dtype in ("i8", "i16", "i32", "i64"):
        storage = TENSOR_TYPES[dtype][1]
        info = np.iinfo(storage)
        # Python ints, because numpy compares uint64 with int64 bounds as float64.
        lo, hi = int(array.min()), int(array.max())
        if lo < info.min or hi > info.max:
            raise ValueError(f"tensor {name!r}: values [{lo}, {hi}] do not fit {dtype}")
        return array.astype(storage).tobytes()
    if dtype == "f64":
        return array.astype("<f8").tobytes()

    with np.errstate(over="ignore"):
        x32 = array.astype(np.float32)
        _check_no_overflow(name, "f32", array, x32)
        if dtype == "f32":
            return x32.astype("<f4").tobytes()
        if dtype == "f16":
            out = x32.astype("<f2")
            _check_no_overflow(name, dtype, x32, out)
            return out.tobytes()
        if dtype == "bf16":
            bits = f32_to_bf16_bits(x32)
            _check_no_overflow(name, dtype, x32, _bf16_bits_to_f32(bits))
            return bits.tobytes()
        # q8_0
        if not np.isfinite(x32).all():
            raise ValueError(f"tensor {name!r}: q8_0 cannot encode NaN or Inf")
        blocks = quantize_q8_0(x32)
        if not np.isfinite(blocks["d"]).all():
            raise ValueError(f"tensor {name!r}: max |x| {np.abs(x32).max()!r} makes the "
                             f"q8_0 scale overflow f16")
        return blocks.tobytes()


def _bf16_bits_to_f32(bits):
    return (bits.astype(np.uint32) << 16).view(np.float32)


def _metadata_type_name(type_):
    """Normalise a metadata type argument; returns (scalar name or "array", elem name)."""
    if isinstance(type_, tuple):
        if len(type_) != 2 or type_[0] != "array":
            raise ValueError(f"array type must be ('array', elem_type), got {type_!r}")
        if type_[1] not in META_TYPES or type_[1] == "array":
            raise ValueError(f"unknown or nested array element type {type_[1]!r}")
        return "array", type_[1]
    if type_ not in META_TYPES or type_ == "array":
        raise ValueError(f"unknown metadata type {type_!r}")
    return type_, None


def _encode_scalar(key, value, type_):
    if type_ == "string":
        if not isinstance(value, str):
            raise TypeError(f"{key}: string value must be str, got {type(value).__name__}")
        return _gguf_string(value)
    if type_ == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"{key}: bool value must be bool, got {type(value).__name__}")
        return struct.pack("<B", int(value))
    if isinstance(value, (bool, np.bool_)):  # bool is an int subclass; almost surely a slip
        raise TypeError(f"{key}: {type_} value must be a number, got bool")
    if type_ in ("f32", "f64"):
        if not isinstance(value, (int, float, np.integer, np.floating)):
            raise TypeError(f"{key}: {type_} value must be a number, "
                            f"got {type(value).__name__}")
        try:
            return struct.pack("<" + _META_STRUCT[type_], float(value))
        except OverflowError:
            raise ValueError(f"{key}: {value!r} is out of range for {type_}") from None
    try:
        value = operator.index(value)
    except TypeError:
        raise TypeError(f"{key}: {type_} value must be an integer, "
                        f"got {type(value).__name__}") from None
    lo, hi = _META_INT_RANGE[type_]
    if not lo <= value <= hi:
        raise ValueError(f"{key}: {value} is out of range for {type_} [{lo}, {hi}]")
    return struct.pack("<" + _META_STRUCT[type_], value)


def _encode_value(key, value, type_):
    """u32 type id + encoded value."""
    scalar, elem = _metadata_type_name(type_)
    if scalar != "array":
        return struct.pack("<I", META_TYPES[scalar]) + _encode_scalar(key, value, scalar)
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise TypeError(f"{key}: array value must be a sequence, got {type(value).__name__}")
    values = list(value)
    parts = [struct.pack("<IIQ", META_TYPES["array"], META_TYPES[elem], len(values))]
    parts += [_encode_scalar(f"{key}[{i}]", v, elem) for i, v in enumerate(values)]
    return b"".join(parts)


# ------------------------------------------------------------------------------ writer

class Writer:
    """Collects metadata and tensors for one text2hoi file; see the module docstring."""

    def __init__(self, model_kind, name, tool="weights_tools/t2h_gguf.py",
                 tool_version="1"):
        for label, v in (("model_kind", model_kind), ("name", name), ("tool", tool),
                         ("tool_version", tool_version)):
            if not isinstance(v, str) or not v:
                raise ValueError(f"{label} must be a non-empty string, got {v!r}")
        self.model_kind = model_kind
        self.name = name
        self.tool = tool
        self.tool_version = tool_version
        self._sources = []
        self._command = None
        self._metadata = OrderedDict()  # key -> encoded type id + value
        self._tensors = OrderedDict()   # name -> (array, dtype)

    def add(self, key, value, type):
        """Add metadata `key` with `value` of `type` (see META_TYPES or ("array", t))."""
        if not isinstance(key, str) or not key:
            raise ValueError(f"metadata key must be a non-empty string, got {key!r}")
        if key in _OWNED_KEYS:
            raise ValueError(f"metadata key {key!r} is written by the Writer itself "
                             f"(use the constructor, add_source or set_command)")
        if key in self._metadata:
            raise ValueError(f"duplicate metadata key {key!r}")
        self._metadata[key] = _encode_value(key, value, type)

    def add_u32(self, key, value):
        self.add(key, value, "u32")

    def add_i32(self, key, value):
        self.add(key, value, "i32")

    def add_f32(self, key, value):
        self.add(key, value, "f32")

    def add_bool(self, key, value):
        self.add(key, value, "bool")

    def add_string(self, key, value):
        self.add(key, value, "string")

    def add_strings(self, key, values):
        self.add(key, values, ("array", "string"))

    def add_array(self, key, values, elem_type):
        self.add(key, values, ("array", elem_type))

    def add_source(self, path):
        """Record "sha256:<hex> <basename>" of an input file in provenance.sources."""
        digest = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                digest.update(chunk)
        self._sources.append(f"sha256:{digest.hexdigest()} {os.path.basename(path)}")

    def set_command(self, command):
        """Record the command line or manifest that made the file (provenance.command)."""
        if not isinstance(command, str):
            raise TypeError(f"command must be str, got {type(command).__name__}")
        self._command = command

    def add_tensor(self, name, array, dtype):
        """Add tensor `name`; `array` is in PyTorch order and is encoded by `write`."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"tensor name must be a non-empty string, got {name!r}")
        if name in self._tensors:
            raise ValueError(f"duplicate tensor name {name!r}")
        if dtype not in TENSOR_TYPES:
            raise ValueError(f"tensor {name!r}: unknown dtype {dtype!r}, expected one of "
                             f"{', '.join(TENSOR_TYPES)}")
        array = np.asarray(array)
        if not 1 <= array.ndim <= MAX_DIMS:
            raise ValueError(f"tensor {name!r}: shape {array.shape} has {array.ndim} "
                             f"dimensions, expected 1 to {MAX_DIMS} (a scalar is shape (1,))")
        if 0 in array.shape:
            raise ValueError(f"tensor {name!r}: shape {array.shape} has a zero dimension")
        allowed_kinds = "fiu" if dtype in _FLOAT_TENSOR_TYPES else "iu"
        if array.dtype.kind not in allowed_kinds:
            raise TypeError(f"tensor {name!r}: cannot store a {array.dtype} array as {dtype}")
        if dtype == "q8_0" and array.shape[-1] % QK8_0:
            raise ValueError(f"tensor {name!r}: q8_0 needs the innermost dimension to be a "
                             f"multiple of {QK8_0}, shape is {array.shape}")
        self._tensors[name] = (array, dtype)

    def _header(self):
        """Header bytes up to the padded data start, and the file offset of the
        checksum value in them (its four bytes are zero)."""
        date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        owned = [
            ("general.architecture", ARCHITECTURE, "string"),
            ("general.alignment", ALIGNMENT, "u32"),
            ("general.name", self.name, "string"),
            ("text2hoi.format_version", FORMAT_VERSION, "u32"),
            ("text2hoi.model_kind", self.model_kind, "string"),
            (PROVENANCE + "tool", self.tool, "string"),
            (PROVENANCE + "tool_version", self.tool_version, "string"),
            (PROVENANCE + "date", date, "string"),
            (PROVENANCE + "sources", self._sources, ("array", "string")),
        ]
        if self._command is not None:
            owned.append((PROVENANCE + "command", self._command, "string"))
        owned.append((CHECKSUM_KEY, 0, "u32"))  # patched once the whole file is written

        kvs = [(key, _encode_value(key, value, type_)) for key, value, type_ in owned]
        kvs += self._metadata.items()
        out = bytearray(struct.pack("<IIQQ", GGUF_MAGIC, GGUF_VERSION,
                                    len(self._tensors), len(kvs)))
        checksum_at = None
        for key, encoded in kvs:
            out += _gguf_string(key)
            if key == CHECKSUM_KEY:
                checksum_at = len(out) + 4  # after the u32 type id
            out += encoded

        offset = 0  # relative to the data start
        for name, (array, dtype) in self._tensors.items():
            dims = array.shape[::-1]  # GGUF lists the innermost dimension first
            out += _gguf_string(name)
            out += struct.pack(f"<I{len(dims)}QIQ", len(dims), *dims,
                               TENSOR_TYPES[dtype][0], offset)
            offset = _align(offset + _tensor_nbytes(dtype, array.shape), ALIGNMENT)
        out += bytes(_align(len(out), ALIGNMENT) - len(out))
        return bytes(out), checksum_at

    def write(self, path):
        """Write the file atomically: a temp file in the same directory, fsync'd, then
        os.replace; on any error the temp file is removed and `path` is untouched."""
        header, checksum_at = self._header()
        path = os.fspath(path)
        tmp = os.path.join(os.path.dirname(os.path.abspath(path)),
                           f".{os.path.basename(path)}.{uuid.uuid4().hex[:12]}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(header)
                crc = zlib.crc32(header)  # the checksum bytes are still zero here
                for name, (array, dtype) in self._tensors.items():
                    data = _encode_tensor(name, array, dtype)
                    padding = bytes(_align(len(data), ALIGNMENT) - len(data))
                    f.write(data)
                    f.write(padding)
                    crc = zlib.crc32(padding, zlib.crc32(data, crc))
                f.seek(checksum_at)
                f.write(struct.pack("<I", crc))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise


# ------------------------------------------------------------------------------ reader

class _Cursor:
    """Bounds-checked little-endian reads over a buffer; errors are FormatErrors."""

    def __init__(self, buf):
        self.buf = buf
        self.pos = 0

    def remaining(self):
        return len(self.buf) - self.pos

    def take(self, n, what):
        if n > self.remaining():
            raise FormatError(f"{what} runs past the end of the file (needs {n} bytes at "
                              f"offset {self.pos}, file is {len(self.buf)} bytes)")
        chunk = self.buf[self.pos:self.pos + n]
        self.pos += n
        return chunk

    def unpack(self, fmt, what):
        size = struct.calcsize("<" + fmt)
        return struct.unpack("<" + fmt, self.take(size, what))

    def string(self, what):
        (n,) = self.unpack("Q", what + " length")
        raw = self.take(n, what)
        try:
            return str(raw, "utf-8")
        except UnicodeDecodeError as e:
            raise FormatError(f"{what} is not valid UTF-8 ({e})") from None


def _read_scalar(cur, type_, what):
    if type_ == "string":
        return cur.string(what)
    (v,) = cur.unpack(_META_STRUCT[type_], what)
    if type_ == "bool":
        if v > 1:
            raise FormatError(f"{what}: bool byte is {v}, expected 0 or 1")
        return bool(v)
    return v


def _read_array(cur, key):
    elem_id, count = cur.unpack("IQ", f"array header of {key!r}")
    if elem_id not in _META_NAMES:
        raise FormatError(f"metadata key {key!r}: unknown array element type {elem_id}")
    elem = _META_NAMES[elem_id]
    if elem == "array":
        raise FormatError(f"metadata key {key!r}: arrays of arrays are not allowed")
    min_size = 8 if elem == "string" else struct.calcsize(_META_STRUCT[elem])
    if count * min_size > cur.remaining():
        raise FormatError(f"metadata key {key!r}: array count {count} cannot fit in the "
                          f"{cur.remaining()} bytes left in the file")
    if elem == "string":
        values = [cur.string(f"{key}[{i}]") for i in range(count)]
    else:
        raw = cur.take(count * min_size, f"array {key!r}")
        values = np.frombuffer(raw, dtype="<" + _META_STRUCT[elem]).tolist()
        if elem == "bool":
            if any(v > 1 for v in values):
                raise FormatError(f"metadata key {key!r}: bool array element not 0 or 1")
            values = [bool(v) for v in values]
    return ("array", elem), values


class GGUFFile:
    """A parsed GGUF file; build it with `read`. Holds the whole file in memory."""

    def __init__(self, buf):
        self._buf = buf
        self.file_size = len(buf)
        self.metadata = OrderedDict()  # key -> (type, value)
        self.tensors = OrderedDict()   # name -> TensorInfo
        self.checksum_ok = None
        self._checksum_computed = None
        self._parse()

    def _parse(self):
        cur = _Cursor(self._buf)
        magic, self.version = cur.unpack("II", "header")
        if magic != GGUF_MAGIC:
            raise FormatError(f"magic is 0x{magic:08x}, expected 0x{GGUF_MAGIC:08x} (GGUF)")
        if self.version != GGUF_VERSION:
            raise FormatError(f"GGUF version is {self.version}, expected {GGUF_VERSION}")
        tensor_count, kv_count = cur.unpack("QQ", "header")
        # Smallest entries: key/name length + type (+ 1 value byte), name + 1 dim + dtype
        # + offset; a count that cannot fit is rejected before looping over it.
        if kv_count * 13 > cur.remaining():
            raise FormatError(f"metadata_kv_count {kv_count} cannot fit in a file of "
                              f"{self.file_size} bytes")
        if tensor_count * 32 > cur.remaining():
            raise FormatError(f"tensor_count {tensor_count} cannot fit in a file of "
                              f"{self.file_size} bytes")

        checksum_at = None
        for i in range(kv_count):
            key = cur.string(f"metadata key #{i}")
            if key in self.metadata:
                raise FormatError(f"duplicate metadata key {key!r}")
            (type_id,) = cur.unpack("I", f"type of metadata key {key!r}")
            if type_id not in _META_NAMES:
                raise FormatError(f"metadata key {key!r}: unknown value type {type_id}")
            type_ = _META_NAMES[type_id]
            if key == CHECKSUM_KEY and type_ == "u32":
                checksum_at = cur.pos
            if type_ == "array":
                self.metadata[key] = _read_array(cur, key)
            else:
                self.metadata[key] = (type_, _read_scalar(cur, type_, f"metadata {key!r}"))

        self.alignment = GGUF_DEFAULT_ALIGNMENT
        if "general.alignment" in self.metadata:
            type_, value = self.metadata["general.alignment"]
            if type_ != "u32" or value == 0 or value & (value - 1):
                raise FormatError(f"general.alignment must be a u32 power of two, "
                                  f"got {type_} {value!r}")
            self.alignment = value

        entries = []
        names = set()
        for i in range(tensor_count):
            name = cur.string(f"tensor name #{i}")
            if name in names:
                raise FormatError(f"duplicate tensor name {name!r}")
            names.add(name)
            (n_dims,) = cur.unpack("I", f"tensor {name!r} n_dims")
            if not 1 <= n_dims <= MAX_DIMS:
                raise FormatError(f"tensor {name!r}: n_dims is {n_dims}, expected 1 to "
                                  f"{MAX_DIMS}")
            dims = cur.unpack(f"{n_dims}Q", f"tensor {name!r} dims")
            type_id, offset = cur.unpack("IQ", f"tensor {name!r} type and offset")
            if 0 in dims:
                raise FormatError(f"tensor {name!r}: GGUF dims {list(dims)} contain a zero")
            if type_id not in _TENSOR_NAMES:
                raise FormatError(f"tensor {name!r}: unknown tensor type {type_id}")
            dtype = _TENSOR_NAMES[type_id]
            if dtype == "q8_0" and dims[0] % QK8_0:
                raise FormatError(f"tensor {name!r}: q8_0 rows of {dims[0]} elements are "
                                  f"not a multiple of {QK8_0}")
            if offset % self.alignment:
                raise FormatError(f"tensor {name!r}: offset {offset} is not a multiple of "
                                  f"{self.alignment}")
            entries.append((name, dtype, tuple(reversed(dims)), offset))

        self.header_size = cur.pos
        self.data_start = _align(cur.pos, self.alignment)
        for name, dtype, shape, offset in entries:
            nbytes = _tensor_nbytes(dtype, shape)  # Python ints: no overflow to check
            start = self.data_start + offset
            if start + nbytes > self.file_size:
                raise FormatError(f"tensor {name!r}: data [{start}, {start + nbytes}) runs "
                                  f"past the end of the file ({self.file_size} bytes)")
            self.tensors[name] = TensorInfo(name, dtype, shape, start, nbytes)

        by_offset = sorted(self.tensors.values(), key=lambda t: t.offset)
        for a, b in zip(by_offset, by_offset[1:]):
            if a.offset + a.nbytes > b.offset:
                raise FormatError(f"tensor {a.name!r} [{a.offset}, {a.offset + a.nbytes}) "
                                  f"overlaps tensor {b.name!r} at {b.offset}")

        if checksum_at is not None:
            view = memoryview(self._buf)
            crc = zlib.crc32(view[:checksum_at])
            crc = zlib.crc32(b"\0\0\0\0", crc)
            self._checksum_computed = zlib.crc32(view[checksum_at + 4:], crc)
            self.checksum_ok = self._checksum_computed == self.metadata[CHECKSUM_KEY][1]

    def validate(self):
        """Raise FormatError unless the file follows the text2hoi contract (FORMAT.md,
        "Validation"); the GGUF structure itself was already checked by `read`."""
        for key, type_ in list(_REQUIRED_KEYS.items()) + list(_PROVENANCE_TYPES.items()):
            if key not in self.metadata:
                if key in _REQUIRED_KEYS:
                    raise FormatError(f"required metadata key {key!r} is missing")
                continue
            found = self.metadata[key][0]
            if found != type_:
                raise FormatError(f"metadata key {key!r} has type {found}, expected {type_}")
        arch = self.value("general.architecture")
        if arch != ARCHITECTURE:
            raise FormatError(f"general.architecture is {arch!r}, expected {ARCHITECTURE!r}")
        if self.alignment != ALIGNMENT:
            raise FormatError(f"general.alignment is {self.alignment}, expected {ALIGNMENT}")
        version = self.value("text2hoi.format_version")
        if version > FORMAT_VERSION:
            raise FormatError(f"text2hoi.format_version is {version}, newer than this "
                              f"reader's {FORMAT_VERSION}")
        if not self.checksum_ok:
            raise FormatError(f"{CHECKSUM_KEY} mismatch: stored "
                              f"0x{self.value(CHECKSUM_KEY):08x}, computed "
                              f"0x{self._checksum_computed:08x} (file corrupted or modified)")

    def value(self, key):
        """The value of metadata `key` without its type."""
        return self.metadata[key][1]

    def raw(self, name):
        """The stored bytes of tensor `name`."""
        t = self.tensors[name]
        return bytes(self._buf[t.offset:t.offset + t.nbytes])

    def tensor(self, name):
        """Tensor `name` in PyTorch shape: float32 for f32/f16/bf16/q8_0, else the
        stored integer or float64 dtype."""
        t = self.tensors[name]
        raw = self.raw(name)
        if t.dtype == "q8_0":
            blocks = np.frombuffer(raw, dtype=_Q8_0_BLOCK)
            values = blocks["d"].astype(np.float32)[:, None] * blocks["q"]
            return values.astype(np.float32).reshape(t.shape)
        stored = np.frombuffer(raw, dtype=TENSOR_TYPES[t.dtype][1])
        if t.dtype == "bf16":
            return _bf16_bits_to_f32(stored).reshape(t.shape)
        if t.dtype == "f16":
            return stored.astype(np.float32).reshape(t.shape)
        return stored.reshape(t.shape).copy()  # writable, independent of the file buffer


def read(path_or_bytes, strict=True):
    """Parse a GGUF file from a path or a bytes-like object. With strict=True (default)
    also `validate()` it as a text2hoi file. Raises FormatError naming the problem."""
    if isinstance(path_or_bytes, (bytes, bytearray, memoryview)):
        buf = bytes(path_or_bytes)
    else:
        with open(path_or_bytes, "rb") as f:
            buf = f.read()
    gguf = GGUFFile(buf)
    if strict:
        gguf.validate()
    return gguf


def amend(src, dst, metadata):
    """Write ``dst``: the file ``src`` with metadata added or replaced (``metadata``: key ->
    (type, value), types as Writer.add), every other key and every tensor's bytes kept as
    they are, the checksum recomputed. The keys the Writer owns cannot be amended. Atomic
    as Writer.write; ``src`` may be ``dst``."""
    f = read(src)
    for key, (type_, value) in metadata.items():
        if key in _OWNED_KEYS:
            raise ValueError(f"metadata key {key!r} is written by the Writer itself")
        f.metadata[key] = (type_, value)
    kvs = [(key, _encode_value(key, value, type_)) for key, (type_, value) in f.metadata.items()]
    out = bytearray(struct.pack("<IIQQ", GGUF_MAGIC, GGUF_VERSION, len(f.tensors), len(kvs)))
    checksum_at = None
    for key, encoded in kvs:
        out += _gguf_string(key)
        if key == CHECKSUM_KEY:
            checksum_at = len(out) + 4
        out += encoded
    for t in f.tensors.values():
        dims = t.shape[::-1]
        out += _gguf_string(t.name)
        out += struct.pack(f"<I{len(dims)}QIQ", len(dims), *dims, TENSOR_TYPES[t.dtype][0], t.offset - f.data_start)
    out += bytes(_align(len(out), f.alignment) - len(out))
    out += f._buf[f.data_start:]
    crc = zlib.crc32(bytes(out[:checksum_at]) + b"\0\0\0\0" + bytes(out[checksum_at + 4:]))
    out[checksum_at:checksum_at + 4] = struct.pack("<I", crc)
    dst = os.fspath(dst)
    tmp = os.path.join(os.path.dirname(os.path.abspath(dst)), f".{os.path.basename(dst)}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        with open(tmp, "xb") as g:
            g.write(out)
            g.flush()
            os.fsync(g.fileno())
        os.replace(tmp, dst)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return read(dst)


# --------------------------------------------------------------------------------- CLI

def _type_label(type_):
    return f"array[{type_[1]}]" if isinstance(type_, tuple) else type_


def _value_label(value, limit=8):
    if isinstance(value, list):
        shown = ", ".join(repr(v) for v in value[:limit])
        more = ", ..." if len(value) > limit else ""
        return f"[{shown}{more}] ({len(value)} items)"
    return repr(value)


def _inspect(path):
    try:
        f = read(path, strict=False)
    except (OSError, FormatError) as e:
        print(f"{path}: {e}", file=sys.stderr)
        return 1
    print(f"{path}: GGUF v{f.version}, {f.file_size} bytes, alignment {f.alignment}, "
          f"header {f.header_size} bytes, data at {f.data_start}")
    print(f"metadata ({len(f.metadata)} keys):")
    width = max((len(k) for k in f.metadata), default=0)
    for key, (type_, value) in f.metadata.items():
        label = f"0x{value:08x}" if key == CHECKSUM_KEY else _value_label(value)
        print(f"  {key:<{width}}  {_type_label(type_):<13}  {label}")
    print(f"tensors ({len(f.tensors)}):")
    rows = [("name", "dtype", "shape", "offset", "nbytes")]
    rows += [(t.name, t.dtype, str(t.shape), str(t.offset), str(t.nbytes))
             for t in f.tensors.values()]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    for r in rows:
        print(f"  {r[0]:<{widths[0]}}  {r[1]:<{widths[1]}}  {r[2]:<{widths[2]}}  "
              f"{r[3]:>{widths[3]}}  {r[4]:>{widths[4]}}")
    try:
        f.validate()
    except FormatError as e:
        print(f"INVALID text2hoi file: {e}")
        return 1
    print("valid text2hoi file (checksum ok)")
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(description="text2hoi GGUF weight file tool")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("inspect", help="print metadata and the tensor table, then validate")
    p.add_argument("file")
    p = sub.add_parser("amend", help="add or replace metadata, keeping every tensor's bytes")
    p.add_argument("file")
    p.add_argument("out")
    p.add_argument("--string", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--f32", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    if args.command == "amend":
        entries = {}
        for type_, items, cast in (("string", args.string, str), ("f32", args.f32, float)):
            for item in items:
                key, sep, value = item.partition("=")
                if not sep:
                    parser.error(f"--{type_} expects KEY=VALUE, got {item!r}")
                entries[key] = (type_, cast(value))
        amend(args.file, args.out, entries)
        return 0
    return _inspect(args.file)


if __name__ == "__main__":
    sys.exit(main())
