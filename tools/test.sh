#!/bin/sh
# The whole test suite, as CI runs it (`make test`): tools, RTL lint, every Rust test (lockstep directed,
# random and property tests, Icarus cross-check, golden model, SEM, firmware), the mutation check that proves
# the lockstep suite fails on broken RTL, synthesis with the resource report, and the bitstream flow's stop
# without ISE.
set -eu
cd "$(dirname "$0")/.."

step() { printf '\n==== %s ====\n' "$*"; }

step "tools"
sh tools/deps.sh

step "RTL lint (verilator --lint-only -Wall)"
make lint

step "Rust formatting (rustfmt.toml)"
if cargo fmt --version >/dev/null 2>&1; then
    cargo fmt --all -- --check
else
    echo "rustfmt not installed (rustup component add rustfmt): formatting check skipped"
fi

step "cargo test --release --workspace"
cargo test --release --workspace --no-fail-fast

step "X and reset: X-unique model, random reset on seeds ${X_SEEDS:-1,2,3,4}; FIFO depths 2 and 64; credit fault"
make test-variants X_SEEDS="${X_SEEDS:-1,2,3,4}"

step "formal: yosys-smtbmc proofs of the FIFO and position invariants, bounded check of the whole core"
make formal

step "mutation check: the suite must fail on each broken RTL"
python3 tools/mutants.py

step "synthesis (Yosys synth_xilinx -family xc3s) and resource report"
make synth

step "Verilog testbenches under Icarus: core smoke test, board top (host packets in, results and pixels out)"
make sim-core
make sim-board

step "bitstream flow without ISE must stop cleanly after synthesis"
set +e
make bitstream >build/hw/bitstream.log 2>&1
rc=$?
set -e
if [ "$rc" -eq 0 ]; then
    echo "bitstream: ISE found, bitstream built"
elif grep -q "ISE not found" build/hw/bitstream.log; then
    grep "ISE" build/hw/bitstream.log | head -5
    echo "bitstream: stopped after synthesis as expected (no ISE on this machine)"
else
    cat build/hw/bitstream.log
    echo "bitstream: failed unexpectedly" >&2
    exit 1
fi

step "all tests passed"
