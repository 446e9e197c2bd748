#!/usr/bin/env bash
# The whole suite as two pytest sessions at once (what `make test` runs): the process tests
# (marker `ros`) in the foreground and the in-process tests beside them under `nice`, so that
# they take the CPU the process tests leave while they wait for other processes, and never the
# CPU a running graph needs. Each session claims a ROS domain of its own (tests/conftest.py).
# The in-process session's output follows the process tests' when both are done; the exit
# status is the process tests' if it is not 0, else the in-process tests'.
#
# Usage (from the checkout, after `source ./activate`): tests/run_suite.sh PATH...
set -u
log="$(mktemp "${TMPDIR:-/tmp}/acld-in-process-tests.XXXXXX")"
nice -n 10 python -m pytest -m "not ros" "$@" >"$log" 2>&1 &
in_process=$!
# A stop of this script (Ctrl-C reaches both sessions by itself) stops the in-process session.
trap 'kill "$in_process" 2>/dev/null; rm -f "$log"' EXIT
python -m pytest -m ros "$@"
ros_status=$?
wait "$in_process"
in_process_status=$?
echo
echo "==================== in-process tests (pytest -m 'not ros', run beside the above) ===================="
cat "$log"
if [ "$ros_status" -ne 0 ]; then
    exit "$ros_status"
fi
exit "$in_process_status"
