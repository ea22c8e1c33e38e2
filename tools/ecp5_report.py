#!/usr/bin/env python3
"""Resource and routed-timing report of the ECP5 flow, from the Yosys netlist and nextpnr-ecp5's --report JSON.

Usage: ecp5_report.py [--fmax-min 50] [--period 40] build/ecp5/ulx3s_top.json build/ecp5/report.json

Prints the mapped cells (LUT4, CCU2C carry, PFUMX/L6MUX21 wide muxes, TRELLIS_FF, TRELLIS_DPR16X4 distributed
RAM, DP16KD block RAM, MULT18X18D) from the netlist, nextpnr's placed utilisation against the device, the routed
Fmax of every clock (nextpnr's own figure, after routing: not an estimate) and the critical path of each clock
split into logic and routing delay; then the estimate of tools/hw_depth.py (--family ecp5: the method of the
Spartan-3 estimate) for the same netlist beside the routed figure, so that the estimate can be judged. Exit status 1 if a clock's routed Fmax is below --fmax-min MHz, or the
report lacks the figures (no clock, no utilisation), else 0.
"""
import argparse
import json
import os
import re
import subprocess
import sys

CELL_ROWS = [
    ("LUT4", "LUT4", "logic LUT4s"),
    ("CCU2C", "CCU2C", "carry cells, 2 LUT4 + carry each"),
    ("PFUMX", "PFUMX", "LUT5 muxes (wide logic, no extra LUT)"),
    ("L6MUX21", "L6MUX21", "LUT6 muxes"),
    ("TRELLIS_DPR16X4", "TRELLIS_DPR16X4", "distributed RAM, 16x4 each"),
    ("TRELLIS_FF", "TRELLIS_FF", "flip-flops"),
    ("DP16KD", "DP16KD", "18 kbit block RAM"),
    ("MULT18X18D", "MULT18X18D", "18x18 multipliers"),
    ("ODDRX1F", "ODDRX1F", "I/O DDR registers (forwarded clocks)"),
]
# nextpnr --report utilisation keys, in print order, with what they are
UTIL_ROWS = [
    ("TRELLIS_COMB", "LUT4 sites (logic, carry, RAM read ports)"),
    ("TRELLIS_FF", "flip-flops"),
    ("TRELLIS_RAMW", "distributed-RAM write ports"),
    ("DP16KD", "block RAM"),
    ("MULT18X18D", "multipliers"),
    ("ALU54B", "DSP accumulators"),
    ("TRELLIS_IO", "user I/O pins"),
    ("IOLOGIC", "I/O registers / DDR"),
    ("DCCA", "global clock buffers"),
    ("EHXPLLL", "PLLs"),
]


def clock_name(n):
    """'$glbnet$clk_25mhz_i$TRELLIS_IO_IN' -> 'clk_25mhz_i'."""
    n = re.sub(r"^\$glbnet\$", "", n)
    return re.sub(r"\$TRELLIS_IO_IN$", "", n)


def estimate(a, routed, errors):
    """The hw_depth.py estimate for the same netlist, beside nextpnr's routed critical path."""
    total, sink, ncells, nroute, mean_route = routed
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "hw_depth.py")
    cmd = [sys.executable, script, "--family", "ecp5", "--top", a.top, "--period", f"{a.period:g}", "--paths", "3",
           "--endpoint", sink, a.netlist]
    r = subprocess.run(cmd, capture_output=True, text=True)
    print()
    print("Estimate beside the routed figure (same netlist): tools/hw_depth.py --family ecp5 --top "
          f"{a.top} --period {a.period:g} --paths 3 --endpoint <routed critical path's end>")
    if r.returncode != 0:
        errors.append(f"hw_depth.py failed: {r.stderr.strip()}")
        return
    print("\n".join("  " + ln for ln in r.stdout.rstrip().splitlines()))
    m_long = re.search(r"longest register-to-register path: ([\d.]+) ns", r.stdout)
    m_end = re.search(r"longest path into \S+ \(estimate\): ([\d.]+) ns, (\d+) LUT levels", r.stdout)
    if not m_long:
        errors.append("hw_depth.py printed no longest register-to-register path")
        return
    est = float(m_long.group(1))
    print(f"  comparison: estimated longest path {est:.1f} ns ({1000.0 / est:.1f} MHz) vs routed critical path "
          f"{total:.2f} ns ({1000.0 / total:.1f} MHz): estimate / routed = {est / total:.2f} "
          f"({'pessimistic' if est >= total else 'OPTIMISTIC'} by {abs(est - total):.2f} ns)")
    if m_end:
        e_end = float(m_end.group(1))
        print(f"  the routed critical path's end register: estimated {e_end:.1f} ns ({m_end.group(2)} LUT levels)"
              f" vs routed {total:.2f} ns ({ncells} cell arcs): estimate / routed = {e_end / total:.2f}")
    print(f"  routing: the estimate charges 1.00 ns per general-routing connection; the routed critical path has "
          f"{nroute} connections, mean {mean_route:.2f} ns")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmax-min", type=float, default=50.0, help="required routed Fmax of every clock, MHz")
    ap.add_argument("--top", default="ulx3s_top")
    ap.add_argument("--period", type=float, default=40.0, help="board clock period for the estimate, ns")
    ap.add_argument("netlist")
    ap.add_argument("report")
    a = ap.parse_args()
    if a.fmax_min <= 0:
        sys.exit(f"ecp5_report: --fmax-min {a.fmax_min} MHz: must be > 0")

    mod = json.load(open(a.netlist))["modules"].get(a.top)
    if mod is None:
        sys.exit(f"ecp5_report: module {a.top} not in {a.netlist}")
    counts = {}
    for c in mod["cells"].values():
        counts[c["type"]] = counts.get(c["type"], 0) + 1
    rep = json.load(open(a.report))
    util = rep.get("utilization", {})
    fmax = rep.get("fmax", {})
    errors = []

    print("Mapped cells (Yosys synth_ecp5 netlist)")
    for _key, t, note in CELL_ROWS:
        print(f"  {t:18s} {counts.get(t, 0):7d}  {note}")
    lut_equiv = counts.get("LUT4", 0) + 2 * counts.get("CCU2C", 0)
    print(f"  LUT4 equivalent    {lut_equiv:7d}  LUT4 + 2 x CCU2C (LUT RAM read ports not included)")
    other = sorted(t for t in counts if t not in {r[1] for r in CELL_ROWS} and not t.startswith("$scopeinfo"))
    if other:
        print("  other cells: " + ", ".join(f"{t} {counts[t]}" for t in other))

    print()
    print("Placed utilisation (nextpnr-ecp5, against the device)")
    print(f"  {'resource':14s} {'used':>7s} {'of':>7s} {'use':>6s}  what")
    if not util:
        errors.append("the nextpnr report has no utilisation section")
    for key, note in UTIL_ROWS:
        if key in util:
            u, av = util[key]["used"], util[key]["available"]
            print(f"  {key:14s} {u:7d} {av:7d} {100.0 * u / av if av else 0.0:5.1f}%  {note}")

    print()
    print(f"Routed timing (nextpnr-ecp5 after routing; required: every clock >= {a.fmax_min:g} MHz)")
    if not fmax:
        errors.append("the nextpnr report has no clock Fmax (no clock constrained?)")
    for clk, f in sorted(fmax.items()):
        ach, con = f["achieved"], f["constraint"]
        ok = ach >= a.fmax_min
        print(f"  clock {clock_name(clk)}: routed Fmax {ach:.2f} MHz = {1000.0 / ach:.2f} ns (constraint "
              f"{con:g} MHz, slack {1000.0 / con - 1000.0 / ach:+.2f} ns at {con:g} MHz; >= {a.fmax_min:g} MHz: "
              f"{'met' if ok else 'NOT MET'})")
        if not ok:
            errors.append(f"clock {clock_name(clk)}: routed Fmax {ach:.2f} MHz < required {a.fmax_min:g} MHz")

    routed_reg = None   # (total ns, sink cell, cell arcs, connections, mean routing per connection)
    for cp in rep.get("critical_paths", []):
        fr, to = cp.get("from", ""), cp.get("to", "")
        segs = cp.get("path", [])
        if not segs:
            continue
        total = sum(s["delay"] for s in segs)
        logic = sum(s["delay"] for s in segs if s["type"] in ("logic", "clk-to-q", "setup"))
        routing = sum(s["delay"] for s in segs if s["type"] == "routing")
        nroute = sum(1 for s in segs if s["type"] == "routing")
        ncells = sum(1 for s in segs if s["type"] == "logic")
        kind = "register to register" if "<async>" not in (fr + to) else "pin path (not constrained by the LPF)"
        print(f"  critical path {clock_name(fr.replace('posedge ', ''))} -> {clock_name(to.replace('posedge ', ''))}"
              f" ({kind}): {total:.2f} ns = logic {logic:.2f} + routing {routing:.2f} ns; {ncells} cell arcs, "
              f"{nroute} connections (mean {routing / nroute if nroute else 0.0:.2f} ns each)")
        print(f"    from {segs[0]['from']['cell']}.{segs[0]['from']['port']}")
        print(f"    to   {segs[-1]['to']['cell']}.{segs[-1]['to']['port']}")
        if "<async>" not in (fr + to) and (routed_reg is None or total > routed_reg[0]):
            routed_reg = (total, segs[-1]["to"]["cell"], ncells, nroute, routing / nroute if nroute else 0.0)

    if routed_reg is not None:
        estimate(a, routed_reg, errors)

    if errors:
        for e in errors:
            print(f"ERROR: {e}")
        sys.exit(1)
    print(f"routed timing: every clock meets {a.fmax_min:g} MHz")


if __name__ == "__main__":
    main()
