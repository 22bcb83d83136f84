#!/usr/bin/env python3
"""Damages a safetensors checkpoint on purpose, for the fault tests (plain Python, no torch).

  edit_checkpoint.py IN OUT set KEY VALUE    metadata KEY = VALUE (VALUE may hold \\xNN escapes)
  edit_checkpoint.py IN OUT del KEY          remove metadata KEY
  edit_checkpoint.py IN OUT nan TENSOR       the first element of TENSOR (F32) becomes NaN
"""
import json
import struct
import sys

src, dst, op, *args = sys.argv[1:]
with open(src, "rb") as f:
    (n,) = struct.unpack("<Q", f.read(8))
    header = json.loads(f.read(n))
    data = bytearray(f.read())
meta = header.setdefault("__metadata__", {})
if op == "set":
    meta[args[0]] = args[1].encode().decode("unicode_escape")
elif op == "del":
    del meta[args[0]]
elif op == "nan":
    begin = header[args[0]]["data_offsets"][0]
    data[begin:begin + 4] = struct.pack("<f", float("nan"))
else:
    sys.exit("unknown operation " + op)
text = json.dumps(header).encode()
text += b" " * (-(8 + len(text)) % 8)
with open(dst, "wb") as f:
    f.write(struct.pack("<Q", len(text)) + text + bytes(data))
