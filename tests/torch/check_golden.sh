#!/usr/bin/env bash
# Regenerates the PyTorch reference files into a scratch copy and checks they equal the committed
# ones, so tests/golden/ is what PyTorch computes, not a hand edit. Exit 77 (skipped) without torch.
set -euo pipefail
src="$(cd "$(dirname "$0")/../.." && pwd)"
/usr/bin/python3 -c "import torch" 2>/dev/null || { echo "python3-torch not installed: skipped"; exit 77; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/tests/torch" "$work/tests/golden"
cp "$src"/tests/torch/*.py "$work/tests/torch/"
status=0
for script in "$work"/tests/torch/make_*_golden.py; do
  /usr/bin/python3 "$script" >/dev/null
done
for f in "$work"/tests/golden/*.txt; do
  name="$(basename "$f")"
  # the first line names the torch version; the numbers must match exactly
  if ! diff <(tail -n +2 "$f") <(tail -n +2 "$src/tests/golden/$name") >/dev/null; then
    echo "tests/golden/$name differs from what PyTorch computes now"; status=1
  else
    echo "tests/golden/$name: matches PyTorch ($(head -1 "$f" | sed 's/.*with //'))"
  fi
done
exit $status
