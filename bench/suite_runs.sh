#!/usr/bin/env bash
# `./mde test` on fresh clones of this repository's HEAD, one after another, as a new user would
# run it: clone, ./mde setup, ./mde test. With --load K, K busy-loop processes run beside each.
#   bench/suite_runs.sh RUNS [--load K] [--out FILE] [-- extra pytest args]
# Appends one row per run to FILE (default bench/results/suite_runs.md): setup and test wall
# times, the pytest summary line, the load average at the start; each run's pytest output is kept
# as suite_run_<time>.log in $TMPDIR. Every run tests the commit HEAD was at when the script started
# (or $SUITE_COMMIT), even if more land meanwhile.
set -uo pipefail
ROOT="${SUITE_ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}"   # SUITE_ROOT: when run from a copy of this script
runs="${1:?usage: bench/suite_runs.sh RUNS [--load K] [--out FILE]}"; shift
load=0; out="$ROOT/bench/results/suite_runs.md"
while [ $# -gt 0 ]; do
  case "$1" in
    --load) load="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --) shift; break ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
mkdir -p "$(dirname "$out")"
[ -f "$out" ] || printf '| when (UTC) | commit | busy loops beside | load avg at start | setup s | tests s | result |\n|---|---|---:|---:|---:|---:|---|\n' > "$out"
commit="${SUITE_COMMIT:-$(git -C "$ROOT" rev-parse --short HEAD)}"
for i in $(seq 1 "$runs"); do
  work="$(mktemp -d)"
  git clone -q "$ROOT" "$work/clone" && git -C "$work/clone" checkout -q "$commit"   # the commit this run started on, whatever lands meanwhile
  busy=()
  for _ in $(seq 1 "$load"); do python3 -c 'while True: pass' & busy+=($!); done
  start_load="$(cut -d' ' -f1 /proc/loadavg)"
  t0=$(date +%s)
  (cd "$work/clone" && ./mde setup > "$work/setup.log" 2>&1)
  t1=$(date +%s)
  (cd "$work/clone" && ./mde test -q "$@" > "$work/test.log" 2>&1)
  t2=$(date +%s)
  for p in "${busy[@]}"; do kill "$p" 2>/dev/null; done
  # ./mde test runs pytest twice (the modules marked alone after the rest): both summaries, joined
  summary="$(grep -E '^[0-9]+ (passed|failed)|^=+ .*(passed|failed).* =+$' "$work/test.log" | sed 's/=//g; s/^ *//; s/ *$//' | paste -sd '+' | sed 's/+/ + /g')"
  failed="$(grep -E '^(FAILED|ERROR) ' "$work/test.log" | cut -c1-160 | tr '\n' ';')"
  printf '| %s | %s | %s | %s | %s | %s | %s %s |\n' "$(date -u +%F\ %H:%M)" "$commit" "$load" "$start_load" \
    "$((t1 - t0))" "$((t2 - t1))" "$summary" "$failed" >> "$out"
  tail -1 "$out"
  keep="${TMPDIR:-${TEMP:-/tmp}}"   # each run's pytest output, for a failure to be read later
  cp "$work/test.log" "$keep/suite_run_$(date +%s).log" 2>/dev/null
  rm -rf "$work"
done
