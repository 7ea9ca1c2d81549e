#!/usr/bin/env bash
# The command line on the real scans in ../shared: `segmap segment` writing a
# readable PLY and JSON, `eval-real` and `compare-scans`. Without ../shared
# the test is skipped (exit 77, ctest's SKIP_RETURN_CODE), saying why.
set -u
segmap=$1; src=$2; shared=$3
source "$(dirname "$0")/check.sh"
pcd="$shared/data/mulls_demo_16scans/demo_data/pcd"
revisit="$shared/data/real_semantickitti/kitti08_revisit_000720_001500"
for d in "$pcd" "$revisit"; do
  [[ -d $d ]] || { echo "SKIP: $d absent (../shared not beside the project)"; exit 77; }
done
tmp=$(mktemp -d)
check 0 "sim for the comparison" "$segmap" sim --route loop:40 --frames 0:2 --threads 2 --out "$tmp/sim"
check 0 "segment real scans" "$segmap" segment "$pcd" --frames 0:4 --config "$src/config/kitti.toml" \
  --ply "$tmp/out.ply" --json "$tmp/out.json"
head -c 3 "$tmp/out.ply" | grep -q ply || { echo "FAIL: no PLY written"; fail=1; }
python3 - "$tmp/out.json" <<'PY' || fail=1
import json, sys
d = json.load(open(sys.argv[1]))
assert len(d["scans"]) == 4, d["scans"]
assert all(s["input_points"] > 100000 for s in d["scans"])
seg = d["segments"]
assert len(seg) >= 3, len(seg)
for s in seg:
  assert s["points"] >= 100 and len(s["centroid"]) == 3 and len(s["extents"]) == 3
  assert set(s["eigen"]) >= {"linearity", "planarity", "scattering"}
print("ok: JSON summary has", len(seg), "segments")
PY
check 0 "eval-real on the real revisit" "$segmap" eval-real "$revisit" "$shared/data/real_semantickitti/kitti00_far_pair_000088_000850" \
  --model "$src/models/segmap64.segmapnn" --turns 1 --json "$tmp/real.json" --plots "$tmp/realplots"
[[ -s $tmp/realplots/kitti08_revisit_000720_001500_roc.png ]] || { echo "FAIL: eval-real plot"; fail=1; }
[[ -z $(ls "$tmp/realplots" | grep -v '\.png$') ]] || { echo "FAIL: eval-real left plot data behind: $(ls "$tmp/realplots")"; fail=1; }
python3 - "$tmp/real.json" <<'PY' || fail=1
import json, sys
d = json.load(open(sys.argv[1]))
assert not d["decimate"], d["decimate"]
revisit = d["sets"][0]
assert revisit["kind"] == "revisit" and d["sets"][1]["kind"] == "labelled"
r = revisit["retrieval"]
assert set(r) == {"segmap_t1", "segmap_int8_t1", "eigen"}, set(r)
assert len(revisit["queries"]) == r["segmap_t1"]["queries"] == len(r["segmap_t1"]["ranks"]) >= 10
assert r["segmap_t1"]["auc"] > r["eigen"]["auc"]
assert "confusion" in d["semantics_semantickitti"] and "building" in d["semantics_semantickitti"]["by_class"]
print("ok: eval-real JSON,", r["segmap_t1"]["queries"], "queries")
PY
check 0 "compare-scans real against simulated" "$segmap" compare-scans "$revisit/a" "$tmp/sim/robot_0" \
  --json "$tmp/compare.json" --plots "$tmp/compareplots"
[[ -s $tmp/compareplots/compare.png && $(ls "$tmp/compareplots") == compare.png ]] || { echo "FAIL: compare-scans plot"; fail=1; }
python3 - "$tmp/compare.json" <<'PY' || fail=1
import json, sys
d = json.load(open(sys.argv[1]))
s = d["statistics"]
for k in ("point.range_m", "point.elevation_deg", "scan.returned_share", "scan.ground_share", "segment.voxels",
        "segment.grid_occupancy", "segment.eigen.linearity", "segment.extent_major_m"):
  assert k in s and 0 <= s[k]["ks"] <= 1, k
assert s["scan.points"]["count_a"] == 1 and s["scan.points"]["count_b"] == 2
print("ok: compare-scans JSON,", len(s), "statistics, mean KS", round(d["mean_ks"], 3))
PY

rm -rf "$tmp"
exit $fail
