#!/usr/bin/env python3
"""Prints the tensor names and metadata keys of a safetensors file (plain Python, no torch), and
the number of entries of the observation normaliser's mean, so a CTest can check what the trainer's
checkpoints hold. Usage: checkpoint_keys.py FILE"""
import json
import struct
import sys

with open(sys.argv[1], "rb") as f:
    (n,) = struct.unpack("<Q", f.read(8))
    header = json.loads(f.read(n))
meta = header.pop("__metadata__", {})
print("tensors:", " ".join(sorted(header)))
print("metadata:", " ".join(sorted(meta)))
print("obs_norm.mean entries:", len(meta.get("odm.obs_norm.mean", "").split()))
