#!/bin/sh
# make bitstream: Xilinx ISE back end on the Yosys EDIF (build/hw/xem3010_top.edf, from make synth).
#
#   ngdbuild (EDIF + rtl/board/xem3010.ucf) -> map -> par -> trce (fails on unmet constraints) -> bitgen
#   -> build/hw/xem3010_top.bit
#
# Usage: tools/ise_flow.sh [PART]      (default xc3s1000-4fg320)
# ISE:   ISE 14.7 is the last release with Spartan-3 (the free WebPACK edition covers the xc3s1000/xc3s1500, to
#        our knowledge). Found through, in this order: ISE_DIR (the ISE install, e.g. /opt/Xilinx/14.7/ISE_DS, whose
#        settings64.sh is sourced), XILINX (the ISE tree, e.g. /opt/Xilinx/14.7/ISE_DS/ISE; its bin/lin64 is put on
#        PATH), or ngdbuild already on PATH.
# Exit:  0 bitstream written; 1 a flow step failed or timing constraints are not met;
#        2 ISE not found (synthesis is done, the flow stops before ngdbuild). Note that make turns any failing
#        recipe into its own exit status 2; call this script directly to tell the cases apart.
set -eu

PART="${1:-xc3s1000-4fg320}"
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
OUT="$ROOT/build/hw"
TOP=xem3010_top
UCF="$ROOT/rtl/board/xem3010.ucf"

# --- find ISE ----------------------------------------------------------------------------------------------
if [ -n "${ISE_DIR:-}" ]; then
    for s in "$ISE_DIR/settings64.sh" "$ISE_DIR/settings32.sh"; do
        if [ -f "$s" ]; then
            # shellcheck disable=SC1090
            . "$s" >/dev/null 2>&1 || true
            break
        fi
    done
fi
if [ -n "${XILINX:-}" ] && ! command -v ngdbuild >/dev/null 2>&1; then
    for d in "$XILINX/bin/lin64" "$XILINX/bin/lin"; do
        [ -x "$d/ngdbuild" ] && PATH="$d:$PATH" && export PATH && break
    done
fi
missing=""
for t in ngdbuild map par trce bitgen; do
    command -v "$t" >/dev/null 2>&1 || missing="$missing $t"
done
if [ -n "$missing" ]; then
    {
        echo "bitstream: Xilinx ISE not found (not on PATH:$missing; ISE_DIR/XILINX unset or not an ISE"
        echo "           install). Synthesis is done"
        echo "           (build/hw/$TOP.edf, report build/hw/resources.txt); stopping before place and route."
        echo "           Point the flow at an ISE 14.7 install with one of:"
        echo "             make bitstream ISE_DIR=/opt/Xilinx/14.7/ISE_DS       (sources its settings64.sh)"
        echo "             make bitstream XILINX=/opt/Xilinx/14.7/ISE_DS/ISE    (uses \$XILINX/bin/lin64)"
        echo "             . /opt/Xilinx/14.7/ISE_DS/settings64.sh && make bitstream"
        echo "           Exit status 2 (make reports it as its usual 2)."
    } >&2
    exit 2
fi
[ -f "$OUT/$TOP.edf" ] || { echo "bitstream: $OUT/$TOP.edf missing: run make synth first" >&2; exit 1; }

cd "$OUT"
step() {
    name="$1"; shift
    echo "bitstream: $name: $*"
    if ! "$@" >"$name.out" 2>&1; then
        tail -n 40 "$name.out" >&2
        echo "bitstream: error: $name failed (build/hw/$name.out)" >&2
        exit 1
    fi
}

# -a: pads for top-level ports that have none (there should be none: Yosys inserted IBUF/OBUF/IOBUF).
step ngdbuild ngdbuild -intstyle xflow -p "$PART" -a -uc "$UCF" -dd _ngo "$TOP.edf" "$TOP.ngd"
# -pr b: pack the pin registers into the IOBs (input and output): the DAC/ADC/FX2 latency and OFFSET figures
# assume they are there.
step map map -intstyle xflow -p "$PART" -pr b -c 100 -o "${TOP}_map.ncd" "$TOP.ngd" "$TOP.pcf"
step par par -intstyle xflow -w -ol high "${TOP}_map.ncd" "$TOP.ncd" "$TOP.pcf"
step trce trce -intstyle xflow -v 10 -u 10 -o "$TOP.twr" "$TOP.ncd" "$TOP.pcf"
# trce exits 0 even when constraints fail: read its summary.
if grep -q "All constraints were met" "$TOP.twr"; then
    echo "bitstream: trce: all constraints met (build/hw/$TOP.twr)"
else
    grep -E "Timing errors:|constraint.*not met|Score:" "$TOP.twr" >&2 || true
    echo "bitstream: error: timing constraints NOT met, see build/hw/$TOP.twr" >&2
    exit 1
fi
step bitgen bitgen -intstyle xflow -w "$TOP.ncd" "$TOP.bit" "$TOP.pcf"
echo "bitstream: wrote build/hw/$TOP.bit"
