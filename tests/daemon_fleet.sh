#!/usr/bin/env bash
# segmapd's roles over DDS on this machine's loopback (docs/fleet.md):
#  - five edge processes (each one robot's front end and description,
#    publishing its batches) and a server process (localization and map) give
#    exactly the localizations and map of one full segmapd on the same robots;
#  - an edge killed mid-run and started again: its stream replayed again, the
#    server drops what it holds: still exactly the full daemon's result;
#  - the server killed mid-run and started again on its snapshots: the edges
#    hold their batches meanwhile and send again what it lacks: every batch of
#    every stream taken once, none lost: again exactly the full daemon's result;
#  - edges that send each segment's point sample once: the same map, the
#    closures still found;
#  - a live server with no [[robot]] tables takes the robots its edges
#    announce (the same map as the full daemon's, the robots' meetings
#    found), refuses a name it cannot label, and restarted on its map takes
#    an announced robot's stream on where the map holds it;
#  - a server refuses an edge whose descriptors another model made, and that
#    edge says what it could not deliver.
#   tests/daemon_fleet.sh SEGMAPD SEGMAP SRC
set -u
segmapd=$1; segmap=$2; src=$3
source "$(dirname "$0")/check.sh"
tmp=$(mktemp -d)
pids=()
trap 'for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null; done; [[ -n ${KEEP_TMP:-} ]] || rm -rf "$tmp"' EXIT
cd "$tmp"
check 0 "sim" "$segmap" sim --route loop:600 --robots 5 --seed 7 --threads 2 --out sim
# Domains of this run alone, so that parallel runs (and this run's parts) do not meet.
domain=$(( $$ % 150 + 20 ))
# config ROLE NAME DOMAIN RATE EXTRA ROBOTS...: ROBOTS are robot_K (with their
# folders unless ROLE is server); EXTRA: more [daemon] lines.
config() {
  local role=$1 name=$2 dom=$3 rate=$4 extra=$5; shift 5
  {
    echo "$description"
    printf '[daemon]\nrole = "%s"\ndds_domain = %d\nstate_dir = "%s"\nrate = "%s"\noptimise_in_background = false\n%s\n' \
      "$role" "$dom" "$name" "$rate" "$extra"
    for r in "$@"; do
      printf '[[robot]]\nname = "%s"\n' "$r"
      [[ $role == server ]] || printf 'dir = "sim/%s"\n' "$r"
    done
  } > "$name.toml"
}
start() { # NAME: runs NAME.toml in the background, its log NAME.log; its pid in $started
  timeout 300 "$segmapd" --config "$1.toml" >> "$1.log" 2>&1 & started=$!; pids+=($started)
}
kill9() { # PID of a start(): the segmapd under its timeout, then the timeout
  pkill -KILL -P "$1"; kill -KILL "$1"; wait "$1" 2>/dev/null
}
segments() { sed -n 's/.*exit: .* scans, \([0-9]*\) segments.*/\1/p' "$1" | tail -1; }
same_as_full() { # WHAT LOCALIZATIONS LOG: bit for bit the full daemon's ($full) localizations and map
  python3 - $full/localizations.jsonl "$2" "$1" <<'PY' || fail=1
import json, sys
a = [json.loads(l) for l in open(sys.argv[1])]
b = [json.loads(l) for l in open(sys.argv[2])]
assert len(a) >= 5, f"the full run found only {len(a)} localizations: nothing to compare"
assert a == b, f"full: {len(a)} localizations, {sys.argv[3]}: {len(b)}; first difference: " + \
    str(next(((x, y) for x, y in zip(a, b) if x != y), None))
print(f"ok: {sys.argv[3]} give the full daemon's {len(a)} localizations, bit for bit")
PY
  [[ -n $full_segments && $full_segments == $(segments "$3") ]] && echo "ok: $1: the same map ($full_segments segments)" \
    || { echo "FAIL: $1: a map of $(segments "$3") segments, the full daemon's $full_segments"; fail=1; }
}
description=$(printf '[description]\ndescriptor = "cnn"\nmodel = "%s/models/segmap64.segmapnn"\nint8 = true\nturns = 1' "$src")
all=(robot_0 robot_1 robot_2 robot_3 robot_4)
full=full
config full full 0 fast "" "${all[@]}"
check 0 "one full segmapd" timeout 300 "$segmapd" --config full.toml
full_segments=$(echo "$LAST_OUT" | sed -n 's/.*exit: .* scans, \([0-9]*\) segments.*/\1/p' | tail -1)

# Five edges and a server.
config server server $domain fast "" "${all[@]}"
start server; server=$started
edges=()
for k in 0 1 2 3 4; do
  config edge edge$k $domain fast "$( ((k == 0)) && echo 'dds_record_batches = true')" robot_$k; start edge$k; edges+=($started)
done
for k in 0 1 2 3 4; do wait ${edges[$k]} || { echo "FAIL: edge $k: $(tail -5 edge$k.log)"; fail=1; }; done
wait $server && echo "ok: five edges and the server exit 0 once every stream ended" || { echo "FAIL: server: $(tail -5 server.log)"; fail=1; }
same_as_full "5 edges + a server" server/localizations.jsonl server.log
scans=$(ls sim/robot_0/velodyne | wc -l)
grep -q "DDS: a server is taking the batches" edge0.log && grep -q "robot_0: end of stream after $scans batches" server.log \
  && echo "ok: the edge waits for a server, the server sees its stream end" || { echo "FAIL: $(cat edge0.log server.log | tail -8)"; fail=1; }
# The edge recorded its stream: every batch and its end, checked record by record; cut, it is named where.
check 0 "segmap batches on the edge's recording" "$segmap" batches edge0/batches-robot_0.smbt --json rec.json
python3 -c "
import json; s = json.load(open('rec.json'))['streams'][0]
assert s['whole'] and s['records'] == $scans + 1 and s['lost'] == 0 and s['end_of_stream'] and s['views'] > 100, s
print(f'ok: the recording holds all {s[\"records\"] - 1} batches and the end, {s[\"views\"]} views of {s[\"segments\"]} segments')" || fail=1
head -c 100000 edge0/batches-robot_0.smbt > cut.smbt
check 1 "a cut recording" "$segmap" batches cut.smbt
expect_text "the cut is named with its offset" "cut.smbt: record at offset"

# Two robots that meet, in one full segmapd: what the restarts below must give.
check 0 "sim of two robots" "$segmap" sim --route loop:600 --robots 2 --seed 7 --threads 2 --out sim2
mv sim sim5 && mv sim2 sim
scans=$(ls sim/robot_0/velodyne | wc -l)
full=full2
config full full2 0 fast "" robot_0 robot_1
check 0 "a full segmapd on robots 0 and 1" timeout 300 "$segmapd" --config full2.toml
full_segments=$(echo "$LAST_OUT" | sed -n 's/.*exit: .* scans, \([0-9]*\) segments.*/\1/p' | tail -1)

# An edge killed mid-run and started again (its replay at the recorded 10 Hz,
# so that the kill lands mid-stream; the fast server waits for it meanwhile).
d2=$((domain + 1))
config server server_e $d2 fast "" robot_0 robot_1
config edge edge_e0 $d2 recorded "" robot_0
config edge edge_e1 $d2 fast "" robot_1
start server_e; server=$started
start edge_e1; e1=$started
start edge_e0; e0=$started
sleep 5
kill9 $e0 && echo "ok: edge 0 killed mid-run"
echo "--- started again" >> edge_e0.log
start edge_e0; e0=$started
wait $e0 && wait $e1 || { echo "FAIL: edges: $(tail -5 edge_e0.log edge_e1.log)"; fail=1; }
wait $server && echo "ok: the server exits 0" || { echo "FAIL: server: $(tail -5 server_e.log)"; fail=1; }
same_as_full "an edge killed and started again" server_e/localizations.jsonl server_e.log
grep -q "robot_0: end of stream after $scans batches" server_e.log && ! grep -q "are lost" server_e.log \
  && echo "ok: the whole stream, nothing lost across the edge's restart" || { echo "FAIL: $(grep 'lost\|end of stream' server_e.log | head -3)"; fail=1; }

# The server killed mid-run and started again on its snapshots (every 0.5 s);
# both edges replay at 10 Hz and hold their batches meanwhile.
d3=$((domain + 2))
config server server_s $d3 fast "snapshot_interval_s = 0.5" robot_0 robot_1
config edge edge_s0 $d3 recorded "dds_outbox_batches = 8" robot_0  # the rest it holds goes to its spool
config edge edge_s1 $d3 recorded "" robot_1
start server_s; server=$started
start edge_s0; s0=$started
start edge_s1; s1=$started
sleep 6
kill9 $server && echo "ok: the server killed mid-run"
sleep 2
echo "--- started again" >> server_s.log
start server_s; server=$started
wait $s0 && wait $s1 && echo "ok: both edges exit 0 after the server's restart" || { echo "FAIL: edges: $(tail -5 edge_s0.log edge_s1.log)"; fail=1; }
wait $server && echo "ok: the restarted server exits 0 once every stream ended" || { echo "FAIL: server: $(tail -5 server_s.log)"; fail=1; }
grep -q "robot_0: the map holds its stream through batch" server_s.log && grep -q "robot_0: a server holds its batches through [1-9]" edge_s0.log \
  && echo "ok: the restarted server takes the streams on where its snapshot held them" || { echo "FAIL: $(grep -i 'stream\|holds' server_s.log edge_s0.log | tail -6)"; fail=1; }
grep -q "robot_1: end of stream after $scans batches" server_s.log && ! grep -q "are lost" server_s.log \
  && echo "ok: the whole streams, nothing lost across the server's restart" || { echo "FAIL: $(grep 'lost\|end of stream' server_s.log | head -3)"; fail=1; }
grep -q "robot_0: a server holds its batches through [1-9][0-9]*: publishing the [0-9]* held after them ([1-9][0-9]* from the spool)" edge_s0.log \
  && [[ ! -e edge_s0/outbox-robot_0.spool ]] && echo "ok: the edge held its batches beyond 8 in its spool, removed at its end" \
  || { echo "FAIL: spool: $(grep 'holds its batches' edge_s0.log; ls edge_s0)"; fail=1; }
# The robots first meet 20 s in, long after the kill: what the server found
# before it (nothing) is not found twice, so the whole run is the full one's.
same_as_full "a server killed and started again" server_s/localizations.jsonl server_s.log

# Edges that send each segment's sample once (with its first view, again once
# it doubled): the server fills the other views in; the same map, and most of
# the closures (their ICP runs on the older samples).
d5=$((domain + 4))
config server server_o $d5 fast "" robot_0 robot_1
for k in 0 1; do config edge edge_o$k $d5 fast "dds_samples_once = true" robot_$k; done
start server_o; server=$started
start edge_o0; o0=$started
start edge_o1; o1=$started
wait $o0 && wait $o1 && wait $server && echo "ok: samples once: edges and server exit 0" || { echo "FAIL: $(tail -3 server_o.log edge_o0.log)"; fail=1; }
[[ $(segments server_o.log) == "$full_segments" ]] && echo "ok: samples once: the full daemon's map ($full_segments segments)" \
  || { echo "FAIL: samples once: $(segments server_o.log) segments, the full daemon's $full_segments"; fail=1; }
n_full=$(wc -l < $full/localizations.jsonl); n_once=$(wc -l < server_o/localizations.jsonl)
(( 4 * n_once >= 3 * n_full )) && echo "ok: samples once: $n_once localizations of the full daemon's $n_full" \
  || { echo "FAIL: samples once: $n_once localizations, the full daemon's $n_full"; fail=1; }

# A live server with no [[robot]] tables: the edges' robots are announced by
# their first batches (fast edges: nothing counts as stale here, and a queue
# holds a whole stream, so that a live server drops nothing). A third
# edge's robot name holds a quote (it would break the metrics' labels): not
# announced, and that edge says what it could not deliver.
d6=$((domain + 5))
config server server_a $d6 recorded "$(printf 'stale_after_s = 0\nqueue_capacity = 1000')"
for k in 0 1; do config edge edge_a$k $d6 fast "" robot_$k; done
{ echo "$description"; printf '[daemon]\nrole = "edge"\ndds_domain = %d\nstate_dir = "edge_q"\nrate = "fast"\ndds_ack_wait_s = 3\n' $d6
  printf '[[robot]]\nname = "robot \\"q\\""\ndir = "sim/robot_0"\n'; } > edge_q.toml
start server_a; server=$started
start edge_a0; a0=$started
start edge_a1; a1=$started
start edge_q; q=$started
wait $a0 && wait $a1 && echo "ok: announced: both edges exit 0 once the server holds their streams" || { echo "FAIL: $(tail -3 edge_a0.log edge_a1.log)"; fail=1; }
wait $q; [[ $? == 1 ]] && grep -q "batches were not acknowledged" edge_q.log && echo "ok: the edge of a name that cannot be announced exits 1, naming it" \
  || { echo "FAIL: edge_q: $(tail -3 edge_q.log)"; fail=1; }
kill -TERM $server; wait $server && echo "ok: the live server stops on SIGTERM" || { echo "FAIL: server_a: $(tail -3 server_a.log)"; fail=1; }
grep -q "robot_0: announced by its edge over DDS" server_a.log && grep -q "robot_1: announced by its edge over DDS" server_a.log \
  && grep -q "robot 'robot \"q\"'.*cannot announce" server_a.log && echo "ok: the server announces both robots and refuses the third name" \
  || { echo "FAIL: $(grep -i 'announce' server_a.log | head -4)"; fail=1; }
[[ $(segments server_a.log) == "$full_segments" ]] && echo "ok: announced robots: the full daemon's map ($full_segments segments)" \
  || { echo "FAIL: announced robots: $(segments server_a.log) segments, the full daemon's $full_segments"; fail=1; }
python3 - server_a/localizations.jsonl <<'PY' || fail=1
import json, sys
locs = [json.loads(l) for l in open(sys.argv[1])]
met = [l for l in locs if {l["source_robot"], l["target_robot"]} == {"robot_0", "robot_1"}]
assert met, f"no localization between the announced robots ({len(locs)} in all)"
print(f"ok: announced robots: {len(met)} localizations between them")
PY
# Restarted on its map, the server takes robot_0's stream on where it stands: the edge's replay from the start adds nothing.
echo "--- started again" >> server_a.log
start server_a; server=$started
start edge_a0; a0=$started
wait $a0 && echo "ok: the edge replayed to the restarted server exits 0" || { echo "FAIL: $(tail -3 edge_a0.log)"; fail=1; }
kill -TERM $server; wait $server
grep -q "robot_0: the map holds its stream through batch $scans: taken on from there" server_a.log \
  && [[ $(segments server_a.log) == "$full_segments" ]] && echo "ok: the announced robot's stream taken on from the map, nothing added twice" \
  || { echo "FAIL: restart: $(grep 'holds its stream\|segments' server_a.log | tail -3)"; fail=1; }

# An edge whose descriptors are eigen features, against a CNN server: refused, named; the edge says what it could not deliver.
d4=$((domain + 3))
config server server2 $d4 fast "" robot_0
description=$(printf '[description]\ndescriptor = "eigen"') config edge edge2 $d4 fast "dds_ack_wait_s = 3" robot_0
start server2; server=$started
check 1 "an eigen-features edge: not delivered" timeout 120 "$segmapd" --config edge2.toml
expect_text "the edge names what it could not deliver" "batches were not acknowledged by a server within 3 s"
kill -TERM $server; wait $server
grep -q "DDS: robot 'robot_0': its descriptors were made by eigen" server2.log \
  && echo "ok: the server refuses an edge of other descriptors, naming them" || { echo "FAIL: no refusal: $(tail -5 server2.log)"; fail=1; }
[[ ! -s server2/localizations.jsonl ]] && echo "ok: nothing of it localized" || { echo "FAIL: the refused edge's batches were localized"; fail=1; }
exit $fail
