#!/usr/bin/env bash
# segmapd as a process: usage, bad configs refused with file:line, signals
# (SIGTERM drains and snapshots, SIGHUP reloads, SIGUSR1 exports), a restart
# loading the snapshot, a per-robot ICP switch, the state directory under
# faults (a file-size limit, removed while serving), and the systemd unit verified.
set -u
segmapd=$1; segmap=$2; src=$3
source "$(dirname "$0")/check.sh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

check 0 "--help" "$segmapd" --help
check 2 "no --config" "$segmapd"
check 2 "unknown argument" "$segmapd" --config x --frobnicate
printf '[daemon]\nstate_dir = "%s/s"\nsnapshot_every = 3\n' "$tmp" > "$tmp/bad.toml"
check 2 "unknown key" "$segmapd" --config "$tmp/bad.toml"
expect_text "unknown key message" "bad.toml:3: daemon.snapshot_every: unknown key"
printf '[daemon]\ncpus = "0-3"\n' > "$tmp/cpus.toml"
check 2 "CPU list of the wrong type" "$segmapd" --config "$tmp/cpus.toml"
expect_text "CPU list message" "cpus.toml:2: daemon.cpus: expected an array of integers"
check 0 "segmapd --help" "$segmapd" --help
check 2 "segmapd without --config" "$segmapd"
expect_text "missing --config message" "segmapd: --config is required (see 'segmapd --help')"
check 2 "segmapd with an unknown rate" "$segmapd" --config x --rate slow
[[ $(echo "$LAST_OUT" | wc -l) -eq 1 ]] || { echo "FAIL: segmapd misuse must print one line: $LAST_OUT"; fail=1; }
check 2 "the service's config without the installed model" "$segmapd" --config "$src/config/segmapd.toml" --check-config
expect_text "missing model message" "segmapd.toml:9: description.model: /usr/local/share/segmap/models/segmap64.segmapnn: cannot open"

# A small world: robot 0 with recorded odometry, robot 1 with ICP only.
check 0 "sim" "$segmap" sim --route loop:120 --robots 2 --threads 2 --out "$tmp/sim"
rm -f "$tmp/sim/robot_1/odometry.txt"
cat > "$tmp/run.toml" <<TOML
[daemon]
state_dir = "$tmp/state"
socket = "$tmp/segmapd.sock"
report_interval_s = 0.5
snapshot_interval_s = 0
[[robot]]
dir = "$tmp/sim/robot_0"
[[robot]]
dir = "$tmp/sim/robot_1"
odometry = "icp"
[[robot]]
name = "live"
TOML
check 0 "--check-config" "$segmapd" --config "$tmp/run.toml" --check-config
"$segmapd" --config "$tmp/run.toml" --rate fast > "$tmp/log1" 2>&1 &
pid=$!
for _ in $(seq 200); do [[ -S $tmp/segmapd.sock ]] && break; sleep 0.05; done
[[ -S $tmp/segmapd.sock ]] || { echo "FAIL: no socket"; fail=1; }
# Wait until both replays are done (a socket keeps the daemon serving).
for _ in $(seq 600); do [[ $(grep -c "replay done" "$tmp/log1") -eq 2 ]] && break; sleep 0.1; done
sed -i 's/report_interval_s = 0.5/report_interval_s = 0.7/' "$tmp/run.toml"
kill -HUP $pid; sleep 0.5
kill -USR1 $pid; sleep 0.5
kill -TERM $pid; wait $pid; rc=$?
LAST_OUT=$(cat "$tmp/log1")
[[ $rc -eq 0 ]] && echo "ok: SIGTERM exits 0" || { echo "FAIL: SIGTERM exit $rc: $LAST_OUT"; fail=1; }
expect_text "ready" "ready: 3 robots"
expect_text "descriptor named" "descriptor: eigen features, 7 values$"
expect_text "ICP robot" "robot_1: $tmp/sim/robot_1, 60 scans (ICP odometry"
expect_text "reload" "reload: daemon.report_interval_s applied"
expect_text "export with eigen features" "export: the map holds eigen features"
expect_text "final snapshot" "snapshot $tmp/state/snapshot-00000001.segmap written"
python3 -c "import json,sys; d=json.load(open(sys.argv[1])); assert d['stages']['odometry']['count'] == 60" \
  "$tmp/state/latency.json" || { echo "FAIL: no odometry stage in latency.json"; fail=1; }
check 0 "--check-state" "$segmapd" --config "$tmp/run.toml" --check-state
expect_text "check-state" "loaded: $tmp/state/snapshot-00000001.segmap"
# A restart loads it; SIGINT stops as cleanly.
"$segmapd" --config "$tmp/run.toml" > "$tmp/log2" 2>&1 &
pid=$!
for _ in $(seq 200); do grep -q "ready:" "$tmp/log2" && break; sleep 0.05; done
kill -INT $pid; wait $pid; rc=$?
LAST_OUT=$(cat "$tmp/log2")
[[ $rc -eq 0 ]] || { echo "FAIL: SIGINT exit $rc"; fail=1; }
expect_text "restart loads the snapshot" "map loaded from $tmp/state/snapshot-00000001.segmap"
# The state holds eigen features: a config describing with the CNN refuses it,
# exit 2 (the unit's RestartPreventExitStatus), and leaves the snapshots alone.
{ printf '[description]\ndescriptor = "cnn"\nmodel = "%s/models/segmap64.segmapnn"\n' "$src"; cat "$tmp/run.toml"; } > "$tmp/cnn.toml"
ls -l "$tmp/state"/snapshot-* > "$tmp/before"
check 1 "--check-state of another descriptor's map" "$segmapd" --config "$tmp/cnn.toml" --check-state
expect_text "check-state names it" "foreign: $tmp/state/snapshot-00000002.segmap: its descriptors were made by eigen features"
check 2 "start on another descriptor's map" "$segmapd" --config "$tmp/cnn.toml" --rate fast
expect_text "start names the way out" "move the snapshots out of $tmp/state to begin a new map"
ls -l "$tmp/state"/snapshot-* | cmp -s - "$tmp/before" || { echo "FAIL: the snapshots changed"; fail=1; }

# The state directory under faults while serving: a file-size limit (writes
# fail with EFBIG, the daemon is not killed), the limit lifted (snapshots come
# again), the directory removed (made again, snapshots and events resume).
cat > "$tmp/faults.toml" <<TOML
[daemon]
state_dir = "$tmp/fstate"
socket = "$tmp/faults.sock"
snapshot_interval_s = 0.3
report_interval_s = 0.3
[[robot]]
dir = "$tmp/sim/robot_0"
TOML
# The log goes through a pipe: the file-size limit would hold a log file too.
"$segmapd" --config "$tmp/faults.toml" --rate fast > >(cat > "$tmp/flog") 2>&1 &
pid=$!
# wait_log PATTERN [N]: until the log holds PATTERN at least N times (default 1), at most 30 s.
wait_log() { for _ in $(seq 300); do [[ $(grep -c -- "$1" "$tmp/flog") -ge ${2:-1} ]] && return 0; sleep 0.1; done; return 1; }
wait_log "replay done" && wait_log "snapshot .* written" || { echo "FAIL: no first snapshot: $(cat "$tmp/flog")"; fail=1; }
prlimit --pid "$pid" --fsize=1000:unlimited  # the soft limit alone: lifting a hard one needs CAP_SYS_RESOURCE
wait_log "File too large" 2 && echo "ok: a file-size limit fails the snapshot writes" \
  || { echo "FAIL: no EFBIG report: $(tail -5 "$tmp/flog")"; fail=1; }
kill -0 "$pid" 2>/dev/null && echo "ok: the daemon survives the limit" || { echo "FAIL: the limit killed the daemon"; fail=1; }
[[ -n $(ls "$tmp/fstate"/snapshot-*.segmap 2>/dev/null) ]] || { echo "FAIL: the last good snapshot is gone"; fail=1; }
ls "$tmp/fstate" | grep -q '\.tmp-' && { echo "FAIL: a failed write left its temp file"; fail=1; }
prlimit --pid "$pid" --fsize=unlimited:unlimited
written=$(grep -c "snapshot .* written" "$tmp/flog")
wait_log "snapshot .* written" $((written + 1)) && echo "ok: snapshots resume once the limit is lifted" \
  || { echo "FAIL: no snapshot after the limit: $(tail -5 "$tmp/flog")"; fail=1; }
rm -rf "$tmp/fstate"
for _ in $(seq 300); do [[ -n $(ls "$tmp/fstate"/snapshot-*.segmap 2>/dev/null) ]] && break; sleep 0.1; done
[[ -n $(ls "$tmp/fstate"/snapshot-*.segmap 2>/dev/null) ]] && echo "ok: a removed state directory is made again" \
  || { echo "FAIL: no snapshot after the state directory was removed: $(tail -5 "$tmp/flog")"; fail=1; }
grep -q "state directory .* was gone (removed while running): made again" "$tmp/flog" \
  && echo "ok: the removed state directory is logged" || { echo "FAIL: the removal is not in the log: $(tail -5 "$tmp/flog")"; fail=1; }
kill -TERM "$pid"; wait "$pid"; rc=$?
[[ $rc -eq 0 ]] && echo "ok: SIGTERM after the faults exits 0" || { echo "FAIL: exit $rc after the faults: $(tail -5 "$tmp/flog")"; fail=1; }
[[ -s $tmp/fstate/latency.json ]] || { echo "FAIL: no latency.json in the state directory made again"; fail=1; }

# The unit, pointed at this build's binary.
if command -v systemd-analyze > /dev/null; then
  sed "s|/usr/local/bin/segmapd|$segmapd|" "$src/systemd/segmapd.service" > "$tmp/segmapd.service"
  check 0 "systemd-analyze verify" systemd-analyze verify "$tmp/segmapd.service"
  [[ -z $LAST_OUT ]] || { echo "FAIL: systemd-analyze verify warns: $LAST_OUT"; fail=1; }
else
  echo "FAIL: systemd-analyze not found (scripts/install-deps installs systemd)"; fail=1
fi
exit $fail
