#!/usr/bin/env bash
# segmapd's roles over DDS on this machine's loopback (docs/fleet.md): two
# edge processes (each one robot's front end and description, publishing its
# batches) and a server process (localization and map) give exactly the
# localizations and map of one full segmapd on the same two robots; a
# server refuses an edge whose descriptors another model made.
#   tests/daemon_fleet.sh SEGMAPD SEGMAP SRC
set -u
segmapd=$1; segmap=$2; src=$3
source "$(dirname "$0")/check.sh"
tmp=$(mktemp -d)
pids=()
trap 'for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null; done; rm -rf "$tmp"' EXIT
cd "$tmp"
check 0 "sim" "$segmap" sim --route loop:600 --robots 2 --seed 7 --threads 2 --out sim
# A domain of this run alone, so that parallel runs do not meet.
domain=$(( $$ % 200 + 20 ))
# config ROLE NAME MODEL_LINES ROBOTS...: ROBOTS are robot_K (with their folders unless ROLE is server).
config() {
  local role=$1 name=$2 description=$3; shift 3
  {
    echo "$description"
    printf '[daemon]\nrole = "%s"\ndds_domain = %d\nstate_dir = "%s"\nrate = "fast"\noptimise_in_background = false\n' \
      "$role" "$domain" "$name"
    for r in "$@"; do
      printf '[[robot]]\nname = "%s"\n' "$r"
      [[ $role == server ]] || printf 'dir = "sim/%s"\n' "$r"
    done
  } > "$name.toml"
}
cnn=$(printf '[description]\ndescriptor = "cnn"\nmodel = "%s/models/segmap64.segmapnn"\nint8 = true\nturns = 1' "$src")
config full full "$cnn" robot_0 robot_1
config server server "$cnn" robot_0 robot_1
config edge edge0 "$cnn" robot_0
config edge edge1 "$cnn" robot_1

check 0 "one full segmapd" timeout 300 "$segmapd" --config full.toml
timeout 300 "$segmapd" --config server.toml > server.log 2>&1 & server=$!; pids+=($server)
timeout 300 "$segmapd" --config edge0.toml > edge0.log 2>&1 & e0=$!; pids+=($e0)
timeout 300 "$segmapd" --config edge1.toml > edge1.log 2>&1 & e1=$!; pids+=($e1)
wait $e0 && echo "ok: edge 0 exits 0" || { echo "FAIL: edge 0: $(tail -5 edge0.log)"; fail=1; }
wait $e1 && echo "ok: edge 1 exits 0" || { echo "FAIL: edge 1: $(tail -5 edge1.log)"; fail=1; }
wait $server && echo "ok: the server exits 0 once both streams ended" || { echo "FAIL: server: $(tail -5 server.log)"; fail=1; }
python3 - full/localizations.jsonl server/localizations.jsonl <<'PY' || fail=1
import json, sys
a = [json.loads(l) for l in open(sys.argv[1])]
b = [json.loads(l) for l in open(sys.argv[2])]
assert len(a) >= 5, f"the full run found only {len(a)} localizations: nothing to compare"
assert a == b, f"full: {len(a)} localizations, edges + server: {len(b)}; first difference: " + \
    str(next(((x, y) for x, y in zip(a, b) if x != y), None))
print(f"ok: 2 edges + a server give the full daemon's {len(a)} localizations, bit for bit")
PY
segments() { sed -n 's/.*exit: .* scans, \([0-9]*\) segments.*/\1/p' "$1" | tail -1; }
full_segments=$(echo "$LAST_OUT" | sed -n 's/.*exit: .* scans, \([0-9]*\) segments.*/\1/p' | tail -1)
[[ -n $full_segments && $full_segments == $(segments server.log) ]] && echo "ok: the same map ($full_segments segments)" \
  || { echo "FAIL: map of $(segments server.log) segments, the full daemon's $full_segments"; fail=1; }
grep -q "DDS: a server is taking the batches" edge0.log && grep -q "robot_0: end of stream after 300 batches" server.log \
  && echo "ok: the edge waits for a server, the server sees its stream end" || { echo "FAIL: $(cat edge0.log server.log | tail -8)"; fail=1; }

# An edge whose descriptors are eigen features, against a CNN server: refused, named.
config server server2 "$cnn" robot_0
config edge edge2 "$(printf '[description]\ndescriptor = "eigen"')" robot_0
timeout 120 "$segmapd" --config server2.toml > server2.log 2>&1 & server=$!; pids+=($server)
check 0 "an eigen-features edge" timeout 120 "$segmapd" --config edge2.toml
sleep 1
kill -TERM $server; wait $server
grep -q "DDS: robot 'robot_0': its descriptors were made by eigen" server2.log \
  && echo "ok: the server refuses an edge of other descriptors, naming them" || { echo "FAIL: no refusal: $(tail -5 server2.log)"; fail=1; }
[[ ! -s server2/localizations.jsonl ]] && echo "ok: nothing of it localized" || { echo "FAIL: the refused edge's batches were localized"; fail=1; }
exit $fail
