#!/usr/bin/env bash
# Set up everything and run the whole test suite once (a failure fails the run).
#
# The ROS tests run real node processes; they wait on events (recorder
# counts, /clock, block seq, status messages, process exits), not on wall
# time (docs/reliability.md).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
source scripts/env.sh
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}
exec python -m pytest -q test "$@"
