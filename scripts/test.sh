#!/usr/bin/env bash
# Set up everything and run the whole test suite once (a failure fails the run).
#
#   scripts/test.sh            every tier (CI: .ci/run), gear_model's doctests included
#   scripts/test.sh --quick    the unit tier: no ROS nodes, browser, dask or long diagnoses
#                              (markers in setup.cfg, assigned in test/conftest.py)
#
# The ROS tests run real node processes; they wait on events (recorder
# counts, /clock, block seq, status messages, process exits), not on wall
# time (docs/reliability.md).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
if [ "${1:-}" = "--quick" ]; then
  shift
  source scripts/env.sh
  export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}
  exec python -m pytest -q -m "not ros and not slow and not browser and not dask" --doctest-modules \
    test gear_model "$@"
fi
# the dashboard's browser tests need headless Chromium (Debian package)
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null \
      || { apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null; }
  else
    echo "scripts/test.sh: chromium is missing: run 'sudo apt-get install chromium' (the dashboard tests need it)" >&2
    exit 1
  fi
fi
source scripts/env.sh
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}
exec python -m pytest -q --doctest-modules test gear_model docs/examples/effects "$@"
