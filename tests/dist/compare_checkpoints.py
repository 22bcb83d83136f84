#!/usr/bin/python3
"""Compares two odm checkpoints tensor by tensor (float32 and float64; plain Python, no torch).

usage: compare_checkpoints.py A B TOLERANCE
Every tensor of A must be in B with the same shape; prints the worst relative difference
|a - b| / max(1, |b|) and exits 1 when it exceeds TOLERANCE or the tensor names differ.
"""
import array
import json
import struct
import sys


def load(path):
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8:8 + n])
    body = data[8 + n:]
    out = {}
    for name, t in header.items():
        if name == "__metadata__":
            continue
        code = {"F32": "f", "F64": "d"}.get(t["dtype"])
        if code is None:
            continue
        a, b = t["data_offsets"]
        values = array.array(code)
        values.frombytes(body[a:b])
        out[name] = (tuple(t["shape"]), values)
    return out


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    a, b, tol = load(sys.argv[1]), load(sys.argv[2]), float(sys.argv[3])
    if sorted(a) != sorted(b):
        print("tensor names differ:", sorted(set(a) ^ set(b)))
        return 1
    worst, where = 0.0, ""
    for name, (shape, x) in a.items():
        shape_b, y = b[name]
        if shape != shape_b:
            print(f"{name}: shape {shape} against {shape_b}")
            return 1
        for u, v in zip(x, y):
            d = abs(u - v) / max(1.0, abs(v))
            if not d <= worst:  # NaN counts as worst
                worst, where = d, name
    print(f"{len(a)} tensors; worst relative difference {worst:.3g} ({where or 'none'}); tolerance {tol:g}")
    return 0 if worst <= tol else 1


if __name__ == "__main__":
    sys.exit(main())
