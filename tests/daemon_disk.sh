#!/usr/bin/env bash
# segmapd's state directory on a disk that fills up, then one remounted
# read-only, while it serves: each failed write is logged, the daemon serves
# on and keeps its last good snapshot, and it writes again once there is room
# or write access again. (A state directory removed while serving:
# tests/daemon_cli.sh.) Mounts a small tmpfs (as root, or in a user namespace
# of its own); exits 77 (skipped) where neither is possible.
set -u
segmapd=$1; segmap=$2
if [[ $EUID -ne 0 && -z ${SEGMAP_DISK_NS:-} ]]; then
  if unshare -rm true 2>/dev/null; then SEGMAP_DISK_NS=1 exec unshare -rm "$0" "$@"; fi
  echo "skip: mounting a tmpfs needs root or user namespaces (unshare -rm), neither is available"; exit 77
fi
source "$(dirname "$0")/check.sh"
tmp=$(mktemp -d)
disk=$tmp/disk
mkdir -p "$disk"
pid=
cleanup() {
  [[ -n $pid ]] && kill -KILL "$pid" 2>/dev/null
  umount "$disk/state" 2>/dev/null
  umount "$disk" 2>/dev/null
  rm -rf "$tmp"
}
trap cleanup EXIT
mount -t tmpfs -o size=4m tmpfs "$disk" 2>/dev/null \
  || { echo "skip: cannot mount a tmpfs here: $(mount -t tmpfs -o size=4m tmpfs "$disk" 2>&1)"; exit 77; }

check 0 "sim" "$segmap" sim --route loop:120 --threads 2 --out "$tmp/sim"
cat > "$tmp/disk.toml" <<TOML
[daemon]
state_dir = "$disk/state"
socket = "$tmp/segmapd.sock"
snapshot_interval_s = 0.3
report_interval_s = 0.3
[[robot]]
dir = "$tmp/sim/robot_0"
TOML
"$segmapd" --config "$tmp/disk.toml" --rate fast > >(cat > "$tmp/log") 2>&1 &
pid=$!
# wait_log PATTERN [N]: until the log holds PATTERN at least N times (default 1), at most 30 s.
wait_log() { for _ in $(seq 300); do [[ $(grep -c -- "$1" "$tmp/log") -ge ${2:-1} ]] && return 0; sleep 0.1; done; return 1; }
written() { grep -c "snapshot .* written" "$tmp/log"; }
# A snapshot in the state directory that a restart would load (read while the daemon serves).
loadable() { "$segmapd" --config "$tmp/disk.toml" --check-state | grep -q "^loaded: "; }
# survives WHAT: the daemon still serves, keeps a loadable snapshot and no temp file.
survives() {
  kill -0 "$pid" 2>/dev/null && echo "ok: the daemon serves on with $1" || { echo "FAIL: $1 stopped the daemon"; fail=1; }
  loadable && echo "ok: the last good snapshot stays loadable with $1" \
    || { echo "FAIL: no loadable snapshot with $1: $(ls -l "$disk/state")"; fail=1; }
  ls -a "$disk/state" | grep -q '\.tmp-' && { echo "FAIL: a failed write left its temp file ($1)"; fail=1; }
}
# resumes WHAT: a snapshot written after WHAT ended.
resumes() {
  local before
  before=$(written)
  wait_log "snapshot .* written" $((before + 1)) && echo "ok: snapshots resume after $1" \
    || { echo "FAIL: no snapshot after $1: $(tail -5 "$tmp/log")"; fail=1; }
}
wait_log "replay done" && wait_log "snapshot .* written" || { echo "FAIL: no first snapshot: $(cat "$tmp/log")"; fail=1; }

# The disk full: a filler takes every free block.
head -c 8M /dev/zero > "$disk/filler" 2>/dev/null
[[ $(df --output=avail "$disk" | tail -1) -eq 0 ]] || echo "note: $(df --output=avail "$disk" | tail -1) kB still free"
wait_log "No space left on device" 2 && echo "ok: a full disk fails the writes, logged" \
  || { echo "FAIL: no ENOSPC report: $(tail -5 "$tmp/log")"; fail=1; }
survives "a full disk"
rm -f "$disk/filler"
resumes "room was made"

# Read-only: a read-only bind mount over the state directory (remounting the
# tmpfs itself is refused while the daemon holds files open for writing).
mount --bind "$disk/state" "$disk/state" && mount -o remount,bind,ro "$disk/state" \
  || { echo "FAIL: cannot make the state directory read-only"; fail=1; }
wait_log "Read-only file system" 2 && echo "ok: a read-only state directory fails the writes, logged" \
  || { echo "FAIL: no EROFS report: $(tail -5 "$tmp/log")"; fail=1; }
survives "a read-only disk"
umount "$disk/state"
resumes "write access came back"

kill -TERM "$pid"; wait "$pid"; rc=$?; pid=
[[ $rc -eq 0 ]] && echo "ok: SIGTERM after the faults exits 0" || { echo "FAIL: exit $rc after the faults: $(tail -5 "$tmp/log")"; fail=1; }
loadable && echo "ok: the restart loads the shutdown snapshot" || { echo "FAIL: nothing to load after the shutdown"; fail=1; }
exit $fail
