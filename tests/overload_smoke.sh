#!/usr/bin/env bash
# Keeps perf_overload runnable and what it counts consistent (no latency is
# asserted: that is the benchmark's figure): every frame sent is accepted,
# then described or counted as dropped; every batch localized or counted as
# dropped (for a full queue, or stale: waiting longer than --stale-after); the
# daemon catches up once the senders stop; the watchdog is fed.
set -eu
bench=$1
out=$(mktemp)
trap 'rm -f "$out"' EXIT
"$bench" --route loop:160 --robots 2 --rate 20 --points 3 --seconds 3 --recover-seconds 2 --turns 1 --stale-after 0.2 \
  --json "$out"
python3 - "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
over, rec = d["phases"]
assert over["sent"] == 2 * 20 * 3 and rec["sent"] == 2 * 10 * 2, d["phases"]
f = d["final"]
assert f["accepted"] == over["sent"] + rec["sent"], f
assert d["stale_after_s"] == 0.2, d["stale_after_s"]
assert f["scans"] + f["frames_dropped"] + f["frames_stale"] == f["accepted"], f
assert f["batches"] + f["batches_dropped"] + f["batches_stale"] == f["scans"], f
assert d["catch_up_s"] >= 0, d["catch_up_s"]
assert d["watchdog"]["samples"] > 0 and d["watchdog"]["starved"] == 0, d["watchdog"]
fds = {s["open_fds"] for s in d["every_second"]}  # sampled once the senders are connected
assert fds and max(fds) - min(fds) <= 2, fds
print("ok: perf_overload counts every frame and batch, catches up, feeds the watchdog")
PY
