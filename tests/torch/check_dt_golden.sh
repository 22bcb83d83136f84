#!/usr/bin/env bash
# CTest entry: exit 77 (skipped) without Debian's python3-torch, else dump odm's Decision
# Transformer and compare it with PyTorch. Usage: check_dt_golden.sh <dt_golden_dump binary>
set -euo pipefail
/usr/bin/python3 -c "import torch" 2>/dev/null || { echo "python3-torch not installed: skipped"; exit 77; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$1" "$work"
/usr/bin/python3 "$(dirname "$0")/check_dt_golden.py" "$work"
