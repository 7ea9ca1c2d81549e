#!/usr/bin/env bash
# Keeps perf_frontend runnable and its JSON schema intact (no timing is asserted:
# speed is shown by the benchmark itself, never by a test).
set -eu
bench=$1; shared=$2
data="$shared/data/mulls_demo_16scans/demo_data/pcd"
[[ -d $data ]] || { echo "SKIP: $data absent (../shared not beside the project)"; exit 77; }
out=$(mktemp)
if "$bench" --repeats 0 2> "$out"; then echo "FAIL: --repeats 0 accepted"; exit 1; fi
grep -q "perf_frontend: --repeats: expects an integer >= 1, not '0'" "$out" || { echo "FAIL: misuse text: $(cat "$out")"; exit 1; }
"$bench" --data "$data" --repeats 1 --json "$out"
python3 - "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
for name in ("filter", "voxel", "segment"):
    s = d["stages"][name]
    assert s["median_ms"] > 0 and s["p99_ms"] >= s["median_ms"], (name, s)
assert d["total"]["median_ms"] > 0 and d["cpu"]
assert len(d["by_scan_points"]) == 3 and len(d["by_map_voxels"]) == 4
print("ok: perf_frontend JSON schema")
PY
rm -f "$out"
