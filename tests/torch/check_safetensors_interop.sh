#!/usr/bin/env bash
# CTest entry: exit 77 (skipped) without Debian's python3-torch, else run the interop check.
set -euo pipefail
/usr/bin/python3 -c "import torch" 2>/dev/null || { echo "python3-torch not installed: skipped"; exit 77; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
/usr/bin/python3 "$(dirname "$0")/check_safetensors_interop.py" "$1" "$work"
