#!/usr/bin/env bash
# Run a project job inside the project's environment (scripts/env.sh):
#   run.sh demo   — the main job: plan, execute and compare on the paper's default scenario
#   run.sh test   — the whole test suite; further args go to pytest (`run.sh test -m unit`)
#   run.sh bench  — the benchmarks (installs the benchmark-only peers first)
set -euo pipefail
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
. scripts/env.sh
job="${1:-}"
shift || true
case "$job" in
  demo)
    exec ros2_ws/install/og_planner/lib/og_planner/og-demo "$@"
    ;;
  test)
    mkdir -p ros2_ws/log/ros
    status=0
    python -m pytest -p no:cacheprovider "$@" || status=$?
    # pytest exits 5 when it collected nothing: that is a failure here.
    exit "$status"
    ;;
  bench)
    python -m pip install --quiet --disable-pip-version-check -r requirements-bench.txt 2>&1 \
      | { grep -v '^WARNING: Location' || true; }
    for b in bench/bench_*.py; do
      echo "=== $b"
      python "$b"
    done
    ;;
  *)
    echo "usage: scripts/run.sh demo|test|bench [args]" >&2
    exit 2
    ;;
esac
