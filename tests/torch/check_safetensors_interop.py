#!/usr/bin/python3
"""odm's checkpoints in PyTorch and back: run by CTest with the safetensors_interop executable.

1. odm writes a checkpoint (model + AdamW state + metadata) and a text dump of every tensor;
   safetensors_io.load must give the same names, shapes (biases 1-D, weights out x in) and values,
   and the metadata; a torch.nn module must accept the model part with load_state_dict.
2. safetensors_io.save writes a state dict with known values; odm must load it into its model.
Usage: check_safetensors_interop.py EXE WORKDIR
"""
import math
import os
import subprocess
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import safetensors_io  # noqa: E402

exe, work = sys.argv[1], sys.argv[2]
os.makedirs(work, exist_ok=True)
subprocess.run([exe, "write", work], check=True)
failures = []

tensors, meta = safetensors_io.load(os.path.join(work, "odm.safetensors"))
if meta.get("config") != '{"widths": [3, 5, 2]}':
    failures.append(f"metadata config is {meta.get('config')!r}")
if meta.get("note") != 'quote " backslash \\ tab \t \u00e9 \U0001F600':
    failures.append(f"metadata note is {meta.get('note')!r}")
if meta.get("optim.kind") != "AdamW" or meta.get("optim.steps") != "3":
    failures.append(f"optimizer metadata: {meta.get('optim.kind')!r}, {meta.get('optim.steps')!r}")

lines = open(os.path.join(work, "odm_values.txt")).read().split("\n")
dumped = {}
for i in range(0, len(lines) - 1, 2):
    name = lines[i].split()[0]
    dumped[name] = torch.tensor([float(v) for v in lines[i + 1].split()], dtype=torch.float32)
if set(dumped) != set(tensors):
    failures.append(f"names differ: {sorted(set(dumped) ^ set(tensors))}")
for name, want in dumped.items():
    got = tensors.get(name)
    if got is None:
        continue
    if got.dtype != torch.float32 or not torch.equal(got.reshape(-1), want):
        failures.append(f"{name}: values differ")

# the model part is a state dict of the equivalent torch module
net = torch.nn.ModuleDict({
    "linears": torch.nn.ModuleList([torch.nn.Linear(3, 5), torch.nn.Linear(5, 2)]),
    "norms": torch.nn.ModuleList([torch.nn.LayerNorm(5)]),
})
try:
    net.load_state_dict({k: v for k, v in tensors.items() if not k.startswith("optim.")})
except RuntimeError as e:
    failures.append(f"torch load_state_dict refused odm's tensors: {e}")

kinds, kmeta = safetensors_io.load(os.path.join(work, "odm_kinds.safetensors"))
expect = {
    "f64": torch.tensor([[0.1], [-1e300], [5e-324]], dtype=torch.float64),
    "i64": torch.tensor([-(1 << 62), 123456789012345], dtype=torch.int64),
    "u8": torch.tensor([[0, 1], [254, 255]], dtype=torch.uint8),
    "bool": torch.tensor([True, False]),
    "i32_scalar": torch.tensor(-7, dtype=torch.int32),
    "empty": torch.empty(0, 3),
}
for name, want in expect.items():
    got = kinds.get(name)
    if got is None or got.dtype != want.dtype or got.shape != want.shape or not torch.equal(got, want):
        failures.append(f"odm_kinds {name}: got {got!r}, expected {want!r}")
if kmeta != {"kind": "dtypes"}:
    failures.append(f"odm_kinds metadata {kmeta!r}")

# 2. PyTorch -> odm
state = {}
for i, name in enumerate(sorted(net.state_dict())):
    shape = net.state_dict()[name].shape
    k = torch.arange(math.prod(shape))
    state[name] = (((k * 7 + i) % 17 - 8).to(torch.float32) / 16).reshape(shape)
safetensors_io.save(os.path.join(work, "torch.safetensors"), state, {"written_by": "torch \u00e9"})
r = subprocess.run([exe, "check", work])
if r.returncode != 0:
    failures.append("odm could not load or verify torch.safetensors")

for f in failures:
    print("FAIL:", f)
print(f"safetensors interop: {len(dumped)} odm tensors read in PyTorch, 6 dtypes, torch -> odm: "
      + ("FAILED" if failures else "all equal"))
sys.exit(1 if failures else 0)
