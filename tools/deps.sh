#!/bin/sh
# Make sure the external tools the build needs are present: Verilator >= 5.006 (rtl-sim's build.rs), Icarus
# Verilog (second simulator), Yosys (synthesis), Rust (cargo). Installs from Debian's apt when run as root on a
# Debian/Ubuntu machine; otherwise names what is missing and how to get it.
set -eu

missing=""
need() { command -v "$1" >/dev/null 2>&1 || missing="$missing $2"; }
need verilator verilator
need iverilog iverilog
need yosys yosys

if [ -n "$missing" ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "deps: installing from apt:$missing"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        # shellcheck disable=SC2086
        apt-get install -y -qq $missing >/dev/null
    else
        echo "deps: missing:$missing" >&2
        echo "deps: install them (Debian/Ubuntu: sudo apt-get install$missing), or put them on PATH" >&2
        exit 1
    fi
fi

ver=$(verilator --version | awk '{print $2}')
major=${ver%%.*}
minor=$(echo "${ver#*.}" | sed 's/^0*//; s/[^0-9].*//')
if [ "$major" -lt 5 ] || { [ "$major" -eq 5 ] && [ "${minor:-0}" -lt 6 ]; }; then
    echo "deps: Verilator $ver is too old; rtl-sim needs >= 5.006 (set VERILATOR_ROOT to a newer install)" >&2
    exit 1
fi
command -v cargo >/dev/null 2>&1 || { echo "deps: cargo not found: install Rust from https://rustup.rs" >&2; exit 1; }
echo "deps: verilator $ver, $(iverilog -V 2>/dev/null | head -1 | cut -d' ' -f1-4), $(yosys -V | cut -d' ' -f1-2), $(cargo --version | cut -d' ' -f1-2)"
