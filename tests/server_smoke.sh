#!/usr/bin/env bash
# Keeps perf_server runnable and its counts true (no latency is asserted: that
# is the benchmark's figure): five robots of a simulated loop recorded through
# the edge's robot step, then published over DDS into a real segmapd server;
# every batch of every stream is localized or counted as dropped or stale, the
# server exits 0 on SIGTERM, and the robots that meet are localized.
#   tests/server_smoke.sh PERF_SERVER SEGMAP SEGMAPD
set -eu
bench=$1; segmap=$2; segmapd=$3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$segmap" sim --route loop:600 --robots 5 --seed 7 --threads 2 --out "$tmp/world" > /dev/null
# A domain of its own: daemon_fleet (20-173) may run beside it.
"$bench" --world "$tmp/world" --robots 1,5 --repeats 1 --dds-domain $(($$ % 30 + 200)) --segmapd "$segmapd" --json "$tmp/server.json"
"$segmap" batches "$tmp"/world/batches/*.smbt --json "$tmp/batches.json" 2> /dev/null
python3 - "$tmp/server.json" "$tmp/batches.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
streams = json.load(open(sys.argv[2]))["streams"]
assert len(streams) == 5 and all(s["whole"] and s["end_of_stream"] and s["lost"] == 0 for s in streams), streams
per_robot = [s["records"] - 1 for s in streams]
assert d["streams"] == 5 and [r["robots"] for r in d["runs"]] == [1, 5], d
for run in d["runs"]:
    n = run["robots"]
    assert len(run["trials"]) == 1 and run["median_p99_ms"] == run["trials"][0]["end_to_end"]["p99_ms"], run
    r = run["trials"][0]
    assert r["completed"] and r["server_exit"] == 0, r
    assert r["batches_localized"] + r["dropped"] + r["stale"] == sum(per_robot[:n]), (r, per_robot)
    assert r["end_to_end"]["p50_ms"] > 0 and r["end_to_end"]["max_ms"] >= r["end_to_end"]["p99_ms"], r
one, five = (run["trials"][0] for run in d["runs"])
assert one["localizations"] == 0, one  # one robot on a loop it drives once meets nobody
# One full segmapd finds 42 on these five robots (daemon_fleet); a live server that drops none finds about as many.
assert five["dropped"] + five["stale"] > 0 or five["localizations"] >= 30, five
print(f"ok: perf_server: every batch counted, {five['localizations']} localizations of five robots, "
      f"end to end p99 {five['end_to_end']['p99_ms']:.1f} ms")
PY
