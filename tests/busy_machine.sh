#!/usr/bin/env bash
# The test suite with every core kept busy by a spinning process beside it:
# no test may depend on how fast the machine is (a timeout must be generous or
# relative to the work). CI can run it when it has time:
#   bash tests/busy_machine.sh [pytest args...]
set -uo pipefail
cd "$(dirname "$0")/.."
cores=$(nproc)
pids=()
for _ in $(seq "$cores"); do
    python3 -c "while True: pass" &
    pids+=($!)
done
trap 'kill "${pids[@]}" 2>/dev/null' EXIT
echo "busy_machine: $cores spinning processes beside the suite"
python -m pytest "$@"
