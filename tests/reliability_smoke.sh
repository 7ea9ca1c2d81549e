#!/usr/bin/env bash
# Keeps perf_crash, perf_soak and perf_fuzz_socket runnable and what they count consistent (the
# figures themselves are the benchmarks'): every kill is followed by a restart
# that loads the newest snapshot, nothing damaged; in a short soak every
# frame the chaos client sent is refused for its reason, the watchdog is fed and
# the daemon exits 0. (How many localizations are true is the soak's figure: on
# this world's 10 s passes a robot localizes on its own earlier passes across
# stretches its odometry has drifted over.) Fuzzed through the socket, the
# daemon counts what an independent parser counts and accounts for every frame.
set -eu
crash=$1; soak=$2; segmap=$3; fuzz_socket=$4
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$segmap" sim --route loop:200 --robots 2 --seed 7 --threads 2 --out "$tmp/world" > /dev/null
"$crash" --world "$tmp/world" --trials 4 --max-run 2 --json "$tmp/crash.json" > /dev/null
"$soak" --world "$tmp/world" --minutes 0.4 --turns 1 --json "$tmp/soak.json" > /dev/null
"$fuzz_socket" --inputs 20000 --seconds 60 --json "$tmp/fuzz.json" > /dev/null || true  # judged below, from its JSON
python3 - "$tmp/crash.json" "$tmp/soak.json" "$tmp/fuzz.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
assert c["trials"] == 4 and c["loaded"] + c["no_snapshot_yet"] == 4, c
assert c["loaded_not_newest"] == 0 and c["rejected"] == 0 and c["check_failed"] == 0, c
assert c["exports"]["damaged"] == 0 and c["temp_files_surviving_a_restart"] == 0, c
assert len(c["per_trial"]) == 4, c
print("ok: perf_crash: every restart loads the newest snapshot")
s = json.load(open(sys.argv[2]))
sent, f = s["chaos_sent"], s["daemon_report"]["frames"]
assert sum(sent.values()) > 0, sent
assert f["refused"]["too_large"] == sent.get("oversized", 0), (f, sent)
assert f["refused"]["bad_checksum"] == sent.get("bad_checksum", 0), (f, sent)
assert f["unknown_robot"] == sent.get("unknown_robot", 0), (f, sent)
assert f["refused"]["cut_off"] >= sent.get("cut_in_header", 0) + sent.get("cut_in_points", 0), (f, sent)
assert 0 <= s["localizations"]["true"] <= s["localizations"]["found"], s["localizations"]
assert s["watchdog"]["pings"] > 0 and s["watchdog"]["starved_logged"] == 0, s["watchdog"]
assert s["daemon_exit"] == 0 and s["fds"]["max"] - s["fds"]["min"] <= 2, s
print("ok: perf_soak: chaos refused by reason, localizations true, watchdog fed, exit 0")
z = json.load(open(sys.argv[3]))
assert z["inputs"] == 20000 and z["mismatches"] == [] and not z["daemon_died"] and z["daemon_exit"] == 0, z
e = z["expected"]
assert e["accepted"] > 0 and e["bad_checksum"] > 0 and e["bad_values"] > 0 and e["too_large"] > 0 and e["cut_off"] > 0, e
assert z["daemon_frames"]["accepted"] == e["accepted"] and z["canary_frames"] > 0 and z["ok"], z
print("ok: perf_fuzz_socket: the daemon counts what an independent parser counts, every frame accounted for")
PY
