#!/usr/bin/env python3
"""Resource report of a Yosys-mapped Spartan-3 netlist against the capacity of the chosen part.

Usage: hw_resources.py --part xc3s1000-4fg320 build/hw/xem3010_top.json

Reads the JSON netlist written by tools/synth.ys (cells already mapped to Xilinx primitives), counts the
resources and prints them against the part. Exit status 1 if any resource exceeds the part (or the netlist
holds a primitive this script does not know how to count), else 0.

Capacities: Xilinx DS099, Spartan-3 FPGA Family Data Sheet, Module 1, Table 1 (summary of Spartan-3 attributes)
and the user-I/O-per-package table (FG320: 221 user I/Os for both the XC3S1000 and the XC3S1500). A Spartan-3
slice has two LUT4s and two flip-flops; half of the slices (SLICEM) can be LUT RAM or SRL16.
"""
import argparse
import json
import re
import sys

# device: (slices, lut4 = ff = 2 * slices, distributed RAM kbit, RAMB16, MULT18X18, DCM, global clock buffers)
DEVICES = {
    "xc3s400":  dict(slices=3584,  ram_kbit=56,  bram=16, mult=16, dcm=4, bufg=8),
    "xc3s1000": dict(slices=7680,  ram_kbit=120, bram=24, mult=24, dcm=4, bufg=8),
    "xc3s1500": dict(slices=13312, ram_kbit=208, bram=32, mult=32, dcm=4, bufg=8),
}
# user I/Os by (device, package)
USER_IO = {
    ("xc3s400", "fg320"): 221,
    ("xc3s1000", "fg320"): 221,
    ("xc3s1500", "fg320"): 221,
}

# Cell type -> LUT4s it occupies (logic, or LUT RAM / SRL, which must sit in SLICEM).
LOGIC_LUTS = {"LUT1": 1, "LUT2": 1, "LUT3": 1, "LUT4": 1}
# INV: Yosys -ise writes explicit inverters; ISE map absorbs most into LUT inputs or flip-flop / IOB inverters,
# counted here as one LUT each (an upper bound).
INV_LUTS = {"INV": 1}
RAM_LUTS = {"RAM16X1S": 1, "RAM16X1D": 2, "RAM32X1S": 2, "RAM16X2S": 2, "RAM64X1S": 4, "RAM16X4S": 4,
            "RAM32X2S": 4, "RAM16X8S": 8, "RAM32X4S": 8, "RAM32X8S": 16, "RAM128X1S": 8,
            "SRL16": 1, "SRL16E": 1, "SRLC16": 1, "SRLC16E": 1}
# bits stored by each LUT RAM primitive (a RAM16X1D stores 16 bits in 2 LUT4s: the second is the read copy)
RAM_BITS = {"RAM16X1S": 16, "RAM16X1D": 16, "RAM32X1S": 32, "RAM16X2S": 32, "RAM64X1S": 64, "RAM16X4S": 64,
            "RAM32X2S": 64, "RAM16X8S": 128, "RAM32X4S": 128, "RAM32X8S": 256, "RAM128X1S": 128}
FF_TYPES = {"FD", "FDE", "FDR", "FDRE", "FDS", "FDSE", "FDC", "FDCE", "FDP", "FDPE", "FDRS", "FDRSE", "FDCP",
            "FDCPE"}
FF_TYPES |= {t + "_1" for t in FF_TYPES}
# IOB cells: pads they occupy
PAD_CELLS = {"IBUF": 1, "IBUFG": 1, "OBUF": 1, "OBUFT": 1, "IOBUF": 1, "OFDDRRSE": 1, "OFDDRCPE": 1,
             "IFDDRRSE": 1, "IBUFDS": 2, "IBUFGDS": 2, "OBUFDS": 2, "OBUFTDS": 2, "IOBUFDS": 2}
IOB_DDR = {"OFDDRRSE", "OFDDRCPE", "IFDDRRSE", "FDDRRSE", "FDDRCPE"}   # DDR registers (in the IOB)
MULT_TYPES = {"MULT18X18", "MULT18X18S"}
BRAM_PREFIX = "RAMB16"
CLOCK_TYPES = {"BUFG": "bufg", "BUFGMUX": "bufg", "BUFGCE": "bufg", "DCM": "dcm"}
INFO_TYPES = {"MUXF5", "MUXF6", "MUXF7", "MUXF8", "MUXCY", "XORCY", "MULT_AND", "GND", "VCC"}


def parse_part(part):
    m = re.fullmatch(r"(xc3s\d+)-(\d)([a-z]+\d+)", part.lower())
    if not m:
        sys.exit(f"hw_resources: PART '{part}' is not of the form xc3s1000-4fg320")
    dev, speed, pkg = m.groups()
    if dev not in DEVICES or (dev, pkg) not in USER_IO:
        known = ", ".join(f"{d}-4{k}" for (d, k) in USER_IO)
        sys.exit(f"hw_resources: part '{part}' unknown to this report (known: {known})")
    return dev, speed, pkg


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="xc3s1000-4fg320")
    ap.add_argument("--top", default="xem3010_top")
    ap.add_argument("netlist")
    a = ap.parse_args()
    dev, speed, pkg = parse_part(a.part)
    cap = DEVICES[dev]
    slices = cap["slices"]

    nl = json.load(open(a.netlist))
    mod = nl["modules"].get(a.top)
    if mod is None:
        sys.exit(f"hw_resources: module {a.top} not in {a.netlist}")

    counts = {}
    for cell in mod["cells"].values():
        counts[cell["type"]] = counts.get(cell["type"], 0) + 1

    unknown = []
    logic = inv = ram = ff = pads = mult = bram = ddr = 0
    clk = {"bufg": 0, "dcm": 0}
    for t, n in sorted(counts.items()):
        if t in LOGIC_LUTS:
            logic += n * LOGIC_LUTS[t]
        elif t in INV_LUTS:
            inv += n * INV_LUTS[t]
        elif t in RAM_LUTS:
            ram += n * RAM_LUTS[t]
        elif t in FF_TYPES:
            ff += n
        elif t in PAD_CELLS:
            pads += n * PAD_CELLS[t]
            if t in IOB_DDR:
                ddr += n
        elif t in IOB_DDR:
            ddr += n
        elif t in MULT_TYPES:
            mult += n
        elif t.startswith(BRAM_PREFIX):
            bram += n
        elif t in CLOCK_TYPES:
            clk[CLOCK_TYPES[t]] += n
        elif t in INFO_TYPES:
            pass
        else:
            unknown.append(t)

    port_bits = sum(len(p["bits"]) for p in mod["ports"].values())
    luts = logic + inv + ram
    rows = [
        # name, used, capacity, note
        ("LUT4 (total)", luts, 2 * slices, f"logic {logic} + INV {inv} (upper bound) + LUT RAM/SRL {ram}"),
        ("  LUT RAM / SRL16 LUT4s", ram, slices, "SLICEM LUTs only (half of all LUTs)"),
        ("flip-flops (fabric)", ff, 2 * slices, "IOB DDR registers not included"),
        ("slices (lower bound)", (max(luts, ff) + 1) // 2, slices, "max(LUT4, FF) / 2; ISE packing adds more"),
        ("MULT18X18", mult, cap["mult"], ""),
        ("RAMB16 (18 kbit block RAM)", bram, cap["bram"], ""),
        ("IOBs (user I/O pins)", pads, USER_IO[(dev, pkg)], f"top-level port bits: {port_bits}"),
        ("DCM", clk["dcm"], cap["dcm"], ""),
        ("global clock buffers", clk["bufg"], cap["bufg"], "BUFG / BUFGMUX"),
    ]

    print(f"Resources on {a.part} (capacity: DS099 Table 1 and package table; {slices} slices)")
    print(f"{'resource':30s} {'used':>7s} {'of':>7s} {'use':>6s}  note")
    over = []
    for name, used, capacity, note in rows:
        pct = 100.0 * used / capacity if capacity else 0.0
        flag = "  OVER" if used > capacity else ""
        print(f"{name:30s} {used:7d} {capacity:7d} {pct:5.1f}%  {note}{flag}")
        if used > capacity:
            over.append(name.strip())
    ram_bits = sum(counts.get(t, 0) * b for t, b in RAM_BITS.items())
    print(f"distributed RAM: {ram_bits} bits stored in {ram} LUT4s (the part has {cap['ram_kbit']} kbit "
          f"= {cap['ram_kbit'] * 1024 // 16} single-port LUT4s)")
    print(f"SRL16: {sum(counts.get(t, 0) for t in ('SRL16', 'SRL16E', 'SRLC16', 'SRLC16E'))} "
          f"(Yosys 0.23 does not infer SRL16 for xc3s)")
    print(f"IOB DDR registers (forwarded clocks): {ddr}")
    info = ", ".join(f"{t} {counts[t]}" for t in sorted(INFO_TYPES) if t in counts)
    print(f"carry / wide-mux cells (no extra LUTs): {info}")
    print("cells: " + ", ".join(f"{t} {n}" for t, n in sorted(counts.items())))
    if port_bits != pads:
        print(f"WARNING: {port_bits} top-level port bits but {pads} pads in the netlist")
    if unknown:
        print(f"ERROR: primitive(s) this report cannot count: {', '.join(unknown)} (extend tools/hw_resources.py)")
    if over:
        print(f"ERROR: over the capacity of {a.part}: {', '.join(over)}")
    else:
        print(f"fits {a.part}: yes")
    sys.exit(1 if (over or unknown) else 0)


if __name__ == "__main__":
    main()
