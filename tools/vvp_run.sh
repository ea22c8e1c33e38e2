#!/bin/sh
# Run a self-checking Icarus testbench and fail unless it passed. vvp exits 0 after $finish whatever the
# testbench found, so the verdict is read from its output: the line "<tb>: PASS" must be there, and no line may
# report a failure or an RTL invariant violation (SCAN_ASSERT).
# Usage: tools/vvp_run.sh VVP_BINARY COMPILED.vvp TB_NAME
set -u
vvp=$1 img=$2 tb=$3
log="${img%.vvp}.log"
"$vvp" -n "$img" >"$log" 2>&1
rc=$?
cat "$log"
if [ "$rc" -ne 0 ]; then
    echo "$tb: vvp exited with $rc" >&2; exit 1
fi
if grep -q "SCAN_ASSERT" "$log"; then
    echo "$tb: RTL invariant violated (SCAN_ASSERT above)" >&2; exit 1
fi
if grep -Eq "(^|[^A-Za-z])FAIL" "$log" || ! grep -q "^$tb: PASS" "$log"; then
    echo "$tb: FAILED (no '$tb: PASS' line, or a FAIL line above; log: $log)" >&2; exit 1
fi
