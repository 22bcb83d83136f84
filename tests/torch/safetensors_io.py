#!/usr/bin/python3
"""A small reader and writer of the safetensors format in plain Python + torch.

Debian has no `safetensors` package; this reads and writes the same files (odm's checkpoints,
and what safetensors.torch.save_file writes), so odm weights load into PyTorch modules:

    import safetensors_io
    tensors, metadata = safetensors_io.load("model.safetensors")
    module.load_state_dict({k: v for k, v in tensors.items() if not k.startswith("optim.")})
    safetensors_io.save("out.safetensors", module.state_dict(), {"step": "10"})

The reader checks what odm's C++ reader checks (header length cap, JSON without duplicate keys,
known dtypes, shapes against byte ranges, contiguous ranges covering the buffer exactly) and
raises ValueError naming the file.
"""
import json
import os
import struct
import sys

import torch

MAX_HEADER_BYTES = 100_000_000

DTYPES = {
    "BOOL": torch.bool, "U8": torch.uint8, "I8": torch.int8, "I16": torch.int16,
    "I32": torch.int32, "I64": torch.int64, "F16": torch.float16, "BF16": torch.bfloat16,
    "F32": torch.float32, "F64": torch.float64,
}
NAMES = {v: k for k, v in DTYPES.items()}

if sys.byteorder != "little":
    raise RuntimeError("safetensors_io: the format is little-endian; this host is not")


def _no_duplicates(pairs):
    out = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"key {k!r} appears twice")
        out[k] = v
    return out


def _numel(shape):
    n = 1
    for d in shape:
        n *= d
    return n


def load(path):
    """Returns (dict name -> tensor, metadata dict of str -> str)."""
    with open(path, "rb") as f:
        data = f.read()

    def fail(what):
        raise ValueError(f"{path}: {what}")

    if len(data) < 8:
        fail(f"file is {len(data)} bytes, too short for the 8-byte header length")
    (n,) = struct.unpack("<Q", data[:8])
    if n > MAX_HEADER_BYTES:
        fail(f"header length {n} exceeds the limit of {MAX_HEADER_BYTES} bytes")
    if n > len(data) - 8:
        fail(f"header length {n} runs past the end of the file ({len(data)} bytes)")
    raw = data[8:8 + n]
    if not raw.startswith(b"{"):
        fail("header does not start with '{'")
    try:
        header = json.loads(raw.decode("utf-8"), object_pairs_hook=_no_duplicates)
    except (UnicodeDecodeError, ValueError) as e:
        fail(f"bad header JSON: {e}")
    if not isinstance(header, dict):
        fail("header is not an object")
    metadata = header.pop("__metadata__", {})
    if not isinstance(metadata, dict) or not all(isinstance(v, str) for v in metadata.values()):
        fail("__metadata__ must be an object of strings")

    buffer = data[8 + n:]
    entries = []
    for name, e in header.items():
        if not isinstance(e, dict) or set(e) != {"dtype", "shape", "data_offsets"}:
            fail(f"tensor {name!r} needs exactly dtype, shape and data_offsets")
        dtype, shape, offsets = e["dtype"], e["shape"], e["data_offsets"]
        if dtype not in DTYPES:
            fail(f"unknown dtype {dtype!r} in tensor {name!r}")
        ints = lambda xs: isinstance(xs, list) and all(type(x) is int and x >= 0 for x in xs)
        if not ints(shape) or not ints(offsets) or len(offsets) != 2 or offsets[0] > offsets[1]:
            fail(f"tensor {name!r}: bad shape or data_offsets")
        size = _numel(shape) * torch.empty((), dtype=DTYPES[dtype]).element_size()
        if size != offsets[1] - offsets[0]:
            fail(f"tensor {name!r}: {dtype} {shape} needs {size} bytes, data_offsets give {offsets[1] - offsets[0]}")
        entries.append((offsets[0], offsets[1], name, dtype, shape))
    at = 0
    for begin, end, name, _, _ in sorted(entries):
        if begin != at:
            fail(f"tensor {name!r} starts at buffer byte {begin}, expected {at} (hole or overlap)")
        at = end
    if at != len(buffer):
        fail(f"tensors cover {at} buffer bytes, the file holds {len(buffer)}")

    tensors = {}
    for begin, end, name, dtype, shape in entries:  # header order
        if end == begin:
            t = torch.empty(shape, dtype=DTYPES[dtype])
        else:
            t = torch.frombuffer(bytearray(buffer[begin:end]), dtype=DTYPES[dtype]).reshape(shape)
        tensors[name] = t
    return tensors, dict(metadata)


def save(path, tensors, metadata=None):
    """Writes tensors (dict name -> tensor) and metadata (dict str -> str), atomically."""
    header, blobs, at = {}, [], 0
    if metadata:
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
            raise ValueError("safetensors_io.save: metadata must map str to str")
        header["__metadata__"] = dict(metadata)
    for name, t in tensors.items():
        if name == "__metadata__":
            raise ValueError("safetensors_io.save: '__metadata__' is not a tensor name")
        if t.dtype not in NAMES:
            raise ValueError(f"safetensors_io.save: tensor {name!r} has unsupported dtype {t.dtype}")
        t = t.detach().cpu().contiguous()
        blob = t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""
        header[name] = {"dtype": NAMES[t.dtype], "shape": list(t.shape), "data_offsets": [at, at + len(blob)]}
        blobs.append(blob)
        at += len(blob)
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    text += b" " * ((8 - (8 + len(text)) % 8) % 8)
    tmp = f"{path}.tmp.{os.getpid()}"
    try:
        with open(tmp, "wb") as f:
            f.write(struct.pack("<Q", len(text)))
            f.write(text)
            for blob in blobs:
                f.write(blob)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
