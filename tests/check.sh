# Sourced by the shell tests: `check RC WHAT CMD...` runs a command, compares
# its exit code and keeps its output in LAST_OUT; failures set `fail`.
fail=0
check() { # expected-rc description command...
  local want=$1 what=$2; shift 2
  local out rc
  out=$("$@" 2>&1); rc=$?
  if [[ $rc -ne $want ]]; then echo "FAIL: $what: exit $rc, want $want: $out"; fail=1; else echo "ok: $what"; fi
  LAST_OUT=$out
}
expect_text() { # description pattern: LAST_OUT must contain the pattern
  echo "$LAST_OUT" | grep -q -- "$2" || { echo "FAIL: $1: no '$2' in: $LAST_OUT"; fail=1; }
}
