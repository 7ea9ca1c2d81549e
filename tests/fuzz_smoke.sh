#!/usr/bin/env bash
# A libFuzzer run of every parser's target (built by scripts/run-fuzz into
# build-fuzz with clang, ASan and UBSan). Seeds: the project's configs, real
# scan and model headers, a small simulated scan folder and map. A crash, a
# sanitizer report, a leak or a hang fails the run. SECONDS: the time per target.
#   tests/fuzz_smoke.sh BUILD_FUZZ SRC SHARED SEGMAP [SECONDS] [--runs N]
#                       [--corpus DIR] [--targets "pcd ply ..."] [--json FILE]
# --runs: stop each target after N inputs instead (SECONDS then bounds it);
# --corpus: keep the corpora there (one folder per target) and go on from what
# they hold; --json: per target its inputs, time, corpus and coverage (edges
# and features, libFuzzer's cov/ft) at the start and at the end.
set -u
fuzzdir=$1; src=$2; shared=$3; segmap=$4; shift 4
seconds=8
[[ ${1:-} =~ ^[0-9]+$ ]] && { seconds=$1; shift; }
runs=-1; corpus=; json=; targets="pcd ply kitti config map model frame sensor mcap ros2"
while [[ $# -gt 0 ]]; do
  case $1 in
    --runs) runs=$2; shift 2 ;;
    --corpus) corpus=$2; shift 2 ;;
    --targets) targets=$2; shift 2 ;;
    --json) json=$2; shift 2 ;;
    *) echo "fuzz_smoke.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
if [[ ! -x $fuzzdir/tests/fuzz/fuzz_pcd ]]; then
  echo "FAIL: $fuzzdir has no fuzz targets (scripts/run-fuzz builds them)"; exit 1
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$segmap" sim --route loop:40 --frames 0:3 --threads 2 --out "$tmp/sim" > /dev/null
"$segmap" replay "$tmp/sim/robot_0" --map-out "$tmp/map.segmap" --out "$tmp/replay" > /dev/null
[[ -n $corpus ]] || corpus=$tmp/corpus
for t in pcd ply kitti config map model frame sensor mcap ros2; do mkdir -p "$tmp/seeds/$t" "$corpus/$t"; done
pcd=$(ls "$shared"/data/mulls_demo_16scans/demo_data/pcd/*.pcd 2>/dev/null | head -1)
[[ -n $pcd ]] && head -c 8192 "$pcd" > "$tmp/seeds/pcd/real.pcd"
head -c 4096 "$(ls "$tmp"/sim/robot_0/velodyne/*.bin | head -1)" > "$tmp/seeds/kitti/scan.bin"
"$segmap" segment "$tmp/sim/robot_0" --ply "$tmp/segments.ply" > /dev/null && head -c 8192 "$tmp/segments.ply" > "$tmp/seeds/ply/segments.ply"
printf 'ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty double z\nproperty float intensity\nend_header\n1 2 3 0.5\n4 5 6 0.1\n' > "$tmp/seeds/ply/ascii.ply"
cp "$tmp/sim/robot_0/poses.txt" "$tmp/sim/robot_0/calib.txt" "$tmp/sim/robot_0/times.txt" "$tmp/seeds/kitti/"
cp "$src"/config/*.toml "$tmp/seeds/config/"
cp "$tmp/map.segmap" "$tmp/seeds/map/"
head -c 4096 "$src/models/segmap64.segmapnn" > "$tmp/seeds/model/head.segmapnn"
printf 'SGMF\001\000' > "$tmp/seeds/frame/magic"
printf '[sensor]\nname = "VLP-16"\nbeams = 16\nelevation_max_deg = 15.0\nelevation_min_deg = -15.0\nazimuth_steps = 1800\nrate_hz = 10\nmax_range_m = 100.0\n' > "$tmp/seeds/sensor/vlp16.toml"
printf '[sensor]\nelevations_deg = [2.0, -1.5, 0]\nmin_range_m = 0.5\nrange_noise_m = 0.03\ndropout = 0.1\nmount_height_m = 0.5\n' > "$tmp/seeds/sensor/listed.toml"
# MCAP seeds by the format authors' writer (tests/recordings), when installed:
# three scans of 40 points, each compression.
mkdir -p "$tmp/tiny/velodyne"
python3 - "$tmp/tiny" <<'PY'
import random, struct, sys
d = sys.argv[1]
random.seed(3)
with open(d + "/times.txt", "w") as t, open(d + "/poses.txt", "w") as p:
    for i in range(3):
        with open(f"{d}/velodyne/{i:06d}.bin", "wb") as f:
            for _ in range(40):
                f.write(struct.pack("<4f", random.uniform(-20, 20), random.uniform(-20, 20), random.uniform(-2, 5), 0.5))
        t.write(f"{0.1 * i:.1f}\n")
        p.write(f"1 0 0 {i} 0 1 0 0 0 0 1 0\n")
PY
if [[ -d "$src/tests/recordings/node_modules/@mcap/core" ]]; then
  for c in none lz4 zstd; do
    node "$src/tests/recordings/write_recording.mjs" --out "$tmp/seeds/mcap/$c.mcap" --compression $c --robot "$tmp/tiny" >/dev/null
  done
  node "$src/tests/recordings/write_recording.mjs" --out "$tmp/seeds/mcap/tf.mcap" --tf --organised --truth --robot "$tmp/tiny" >/dev/null
else
  echo "note: no MCAP seeds (tests/recordings has no node_modules: scripts/install-deps)"
fi
printf '\000\000\001\000\000' > "$tmp/seeds/ros2/cdr"
fail=0
report=()
for t in $targets; do
  before=$(ls "$corpus/$t" | wc -l)
  start=$(date +%s.%N)
  out=$("$fuzzdir/tests/fuzz/fuzz_$t" "$corpus/$t" "$tmp/seeds/$t" -runs="$runs" -max_total_time="$seconds" -max_len=65536 \
        -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$tmp/" 2>&1)
  rc=$?
  wall=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')
  runs_done=$(echo "$out" | sed -n 's/^stat::number_of_executed_units: *//p')
  after=$(ls "$corpus/$t" | wc -l)
  # libFuzzer's status lines: "#N INITED cov: C ft: F corp: ..." and the last "#N ... cov: C ft: F ...".
  inited=$(echo "$out" | grep -m1 'INITED cov' || true)
  last=$(echo "$out" | grep -E '^#[0-9]+.*cov: ' | tail -1)
  field() { echo "$1" | sed -n "s/.* $2: \([0-9]*\).*/\1/p"; }
  if [[ $rc -ne 0 ]]; then echo "FAIL: fuzz_$t (exit $rc):"; echo "$out" | tail -40; fail=1
  else echo "ok: fuzz_$t: ${runs_done:-?} inputs in $(printf %.0f "$wall") s, corpus $before -> $after," \
            "cov $(field "$inited" cov) -> $(field "$last" cov), ft $(field "$inited" ft) -> $(field "$last" ft)"; fi
  report+=("$(printf '{"target": "fuzz_%s", "clean": %s, "inputs": %s, "seconds": %.1f, "corpus_before": %s, "corpus_after": %s, "cov_start": %s, "cov_end": %s, "ft_start": %s, "ft_end": %s}' \
      "$t" "$([[ $rc -eq 0 ]] && echo true || echo false)" "${runs_done:-0}" "$wall" "$before" "$after" \
      "$(field "$inited" cov)" "$(field "$last" cov)" "$(field "$inited" ft)" "$(field "$last" ft)" | sed 's/: ,/: null,/g; s/: }/: null}/g')")
done
if [[ -n $json ]]; then
  { echo '{"cpu": "'"$(sed -n 's/^model name\t*: //p' /proc/cpuinfo | head -1), $(nproc) vCPU, family $(sed -n 's/^cpu family\t*: //p' /proc/cpuinfo | head -1)"'", "max_len": 65536, "targets": ['
    (IFS=,; echo "${report[*]}") | sed 's/},{/},\n{/g'
    echo ']}'; } > "$json"
fi
exit $fail
