#!/usr/bin/env bash
# Stress test: the README's test command (`make test`) on a fresh clone of the current
# commit while two busy processes load the machine, N times in a row.
#
#   scripts/stress-test.sh [-n N] [--fresh-venv] [--keep]
#
#   -n N          repetitions (default 2); stops with a non-zero exit at the first failure
#   --fresh-venv  give the clone its own .venv built from requirements.txt (slow, needs the
#                 network); default: reuse this checkout's .venv through a symlink when its
#                 requirements hash (.venv/.og_requirements) matches the clone's
#                 requirements.txt, else a fresh one
#   --keep        keep the clone (its path is printed) instead of deleting it
#
# The clone is of HEAD of the checkout this script runs from (uncommitted changes are not
# tested). ROS discovery stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
# a ROS_DOMAIN_ID; the tests lease their own ids). The busy processes and the clone are
# removed on every exit (trap), also on Ctrl-C.
set -euo pipefail
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
unset ROS_LOCALHOST_ONLY

runs=2
fresh_venv=0
keep=0
while [ $# -gt 0 ]; do
  case "$1" in
    -n) runs="${2:?-n needs a number}"; shift 2 ;;
    --fresh-venv) fresh_venv=1; shift ;;
    --keep) keep=1; shift ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    *) echo "stress-test: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$runs" in ''|*[!0-9]*|0) echo "stress-test: -n needs an integer >= 1, got '$runs'" >&2; exit 2 ;; esac

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
commit="$(git -C "$root" rev-parse HEAD)"
work="$(mktemp -d "${TMPDIR:-/tmp}/og_stress.XXXXXX")"
busy_pids=()

cleanup() {
  local status=$?
  for pid in "${busy_pids[@]}"; do
    kill "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
  if [ "$keep" -eq 1 ]; then
    echo "stress-test: clone kept in $work"
  else
    rm -rf "$work"
  fi
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

echo "stress-test: commit $commit, $runs run(s), clone in $work"
git clone --quiet --no-hardlinks "$root" "$work/og_planner"
git -C "$work/og_planner" checkout --quiet --detach "$commit"
clone="$work/og_planner"

if [ "$fresh_venv" -eq 0 ] && [ -x "$root/.venv/bin/python" ]; then
  want="$(sha256sum < "$clone/requirements.txt" | cut -d' ' -f1)"
  have="$(cat "$root/.venv/.og_requirements" 2>/dev/null || true)"
  if [ "$want" = "$have" ]; then
    ln -s "$(readlink -f "$root/.venv")" "$clone/.venv"
    echo "stress-test: reusing $(readlink -f "$root/.venv") (requirements hash matches)"
  else
    echo "stress-test: the checkout's .venv does not match requirements.txt: fresh set-up"
  fi
fi

# Two busy loops: about two cores taken away from the tests.
for _ in 1 2; do
  ( trap - INT TERM EXIT; exec yes > /dev/null ) &
  busy_pids+=("$!")
done
echo "stress-test: load: busy processes ${busy_pids[*]}"

for i in $(seq 1 "$runs"); do
  start=$(date +%s)
  echo "stress-test: run $i/$runs: make test"
  if ! (cd "$clone" && make test); then
    echo "stress-test: run $i/$runs FAILED after $(( $(date +%s) - start )) s" >&2
    exit 1
  fi
  echo "stress-test: run $i/$runs passed in $(( $(date +%s) - start )) s"
done
echo "stress-test: all $runs run(s) passed under load (commit $commit)"
