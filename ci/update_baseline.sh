#!/usr/bin/env bash
# Rewrite ci/baseline/ from the results of `vlrc-eval demo`.
#
# tests/test_compare_ci_baseline.py runs the demo into a temporary folder and compares every
# result under ci/baseline/ with the file of the same relative path there, with compare's default
# tolerance of each metric's kind (docs/compare.md): a change to the toolkit that shifts any
# metric (either way) fails the suite.
# When such a shift is intended (a fixed bug, a new demo), run this script, look at the diff
# of ci/baseline/ and commit it with the change that caused it.
#
# Only result JSON files (a "schema" of "vlrc-eval/<command>") are copied, with their paths
# relative to the demo folder, so ONNX sidecars or meta.json files of dumps are left out.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
# The demo runs from the temporary folder with a relative --out, so the recorded input paths
# are the same on every machine ("demo/gt", not /tmp/...).
(cd "$tmp" && python -m vlrc_eval demo --out-dir demo --quiet > /dev/null)
rm -rf "$repo/ci/baseline"
mkdir -p "$repo/ci/baseline"
python - "$tmp/demo" "$repo/ci/baseline" <<'PY'
import json
import shutil
import sys
from pathlib import Path

src, dst = Path(sys.argv[1]), Path(sys.argv[2])
copied = []
for path in sorted(src.rglob("*.json")):
    try:
        schema = json.loads(path.read_text(encoding="utf-8")).get("schema", "")
    except (ValueError, AttributeError):
        continue
    if isinstance(schema, str) and schema.startswith("vlrc-eval/"):
        target = dst / path.relative_to(src)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        copied.append(str(path.relative_to(src)))
if not copied:
    sys.exit("update_baseline: the demo wrote no result JSON")
print("ci/baseline: " + ", ".join(copied))
PY
# the fresh baseline must compare clean against the run it came from
python -m vlrc_eval compare "$repo/ci/baseline" "$tmp/demo" --tol '*=0' --quiet > /dev/null
