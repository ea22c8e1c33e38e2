#!/usr/bin/env python3
"""Logic-depth / critical-path ESTIMATE of a Yosys-mapped Spartan-3 (or ECP5) netlist (no place and route).

Usage: hw_depth.py [--part xc3s1000-4fg320] [--period 40] [--paths 5] build/hw/xem3010_top.json
       hw_depth.py --family ecp5 --top ulx3s_top [--period 40] build/ecp5/ulx3s_top.json

There is no open place-and-route tool for Spartan-3, so this is not a timing analysis: it finds the longest
combinational paths between registers in the mapped netlist (flattened, Xilinx primitives) and converts them to
nanoseconds with a per-element delay model, plus a fixed routing delay per general-routing connection. The
figures below are assumptions of this estimate, chosen to be of the order of the -4 speed grade entries of
DS099 (Spartan-3 data sheet, Module 3: CLB, carry and multiplier switching characteristics) and rounded up; they
are not copied from it. The only authority is ISE's trce on a routed design (make bitstream, where ISE exists).

  element                          delay (ns)
  flip-flop clock-to-out (TCKO)    0.72       LUT4 (TILO)           0.61   INV: counted as a LUT
  flip-flop setup                  0.50       MUXF5/F6/F7/F8 data   0.40   select: 0.60
  MUXCY carry in -> out (per bit)  0.06       MUXCY S/DI -> out     0.50   XORCY                 0.75
  MULT18X18 (combinational)        5.00       LUT RAM read = LUT;   write clock -> out        1.90
  block RAM clock -> out           2.80       routing per connection (not carry / F5..F8)     1.00

Fanout is not modelled (1 ns per connection whatever the load): high-fanout nets such as the synchronous reset
(~1300 loads) will be slower after routing; they are short paths with ample slack here.

Why not Yosys's own passes: in Yosys 0.23 `ltp -noff` does not know the Xilinx flip-flop primitives (FDRE ...)
as registers and reports loops through them, and `sta` has timing arcs only for some 7-series cells (none for
MUXCY, XORCY, MUXF5/F6, RAM16X1D, MULT18X18), so neither gives a usable figure for this netlist.

--family ecp5 applies the same method (longest register-to-register path, the same fixed 1.00 ns per general-
routing connection, no fanout) to a synth_ecp5 netlist, so that it can be set beside nextpnr-ecp5's routed figure
for the same netlist (make bitstream BOARD=ecp5 prints both): that comparison is the only check of this
method that the project has. The ECP5 element delays are the speed-grade-6 figures nextpnr-ecp5 0.11 (Lattice
timing data via Project Trellis) reports for these cells on routed paths: tools/ecp5_cell_delays.sh routes
one-path designs (a registered 18x18 multiply, a 32-bit adder, a 16x4 LUT RAM read) and prints them; LUT4,
PFUMX and L6MUX21 are also on this design's critical path (build/ecp5/nextpnr.log):

  element                          delay (ns)
  TRELLIS_FF clock-to-out          0.52       setup                 0.00   LUT4 (any input)      0.24
  PFUMX (LUT5 mux)                 0.26       L6MUX21               0.24   DPR16X4 read (RAD)    0.24
  CCU2C A..D -> COUT               0.45       CIN -> COUT (2 bits)  0.07   CIN / A..D -> S0, S1  0.40 / 0.45
  MULT18X18D (combinational)       3.93       routing per connection (not carry / LUT -> PFUMX -> L6MUX)  1.00

A path between a rising-edge and a falling-edge register (the FX2 pin stage) gets half the period. Paths from or
to pins are listed separately: they are constrained by the OFFSET IN/OUT constraints of the UCF, not by the
period. Exit status is always 0 unless the netlist cannot be read: this is an estimate, it fails nothing.
"""
import argparse
import json
import re
import sys

T_CKO, T_SU, T_LUT, T_NET = 0.72, 0.50, 0.61, 1.00
T_MUXF, T_MUXF_S = 0.40, 0.60
T_CY_CI, T_CY_S, T_XOR = 0.06, 0.50, 0.75
T_MULT, T_RAM_CKO, T_BRAM_CKO = 5.00, 1.90, 2.80
T_IBUF, T_OBUF = 1.80, 3.50   # pad figures, only for the separately listed pin paths

LUTS = {"LUT1", "LUT2", "LUT3", "LUT4"}
MUXF = {"MUXF5", "MUXF6", "MUXF7", "MUXF8"}
FF_BASE = {"FD", "FDE", "FDR", "FDRE", "FDS", "FDSE", "FDC", "FDCE", "FDP", "FDPE", "FDRS", "FDRSE", "FDCP",
           "FDCPE"}
FF_SYNC_PINS = {"D", "CE", "R", "S"}        # CLR / PRE are asynchronous: not timed here
CLOCK_CELLS = {"BUFG", "BUFGMUX", "BUFGCE", "IBUFG", "DCM"}
PAD_IN = {"IBUF": "O", "IOBUF": "O"}
PAD_OUT = {"OBUF": {"I"}, "OBUFT": {"I", "T"}, "IOBUF": {"I", "T"}}
RAM16_READ = {"SPO": re.compile(r"A\d"), "DPO": re.compile(r"DPRA\d")}


# ECP5 (--family ecp5): element delays of nextpnr-ecp5's speed-grade-6 timing model (see the header).
E_CKO, E_SU, E_LUT, E_MUX = 0.52, 0.00, 0.24, 0.26
E_CY_IN, E_CY_CI, E_CY_S_CI, E_CY_S = 0.45, 0.07, 0.40, 0.45
E_MULT, E_BRAM_CKO = 3.93, 2.80   # DP16KD clock-to-out: not measured here (no block RAM in this design)
E_MULT_REG = ("REG_INPUTA_CLK", "REG_INPUTB_CLK", "REG_PIPELINE_CLK", "REG_OUTPUT_CLK")

FAMILY = "xc3s"   # set by main(): "xc3s" or "ecp5"


def ff_edge(t, cell=None):
    if FAMILY == "ecp5":
        if t != "TRELLIS_FF":
            return None
        return "fall" if str((cell or {}).get("parameters", {}).get("CLKMUX", "CLK")).strip() == "INV" else "rise"
    if t.endswith("_1") and t[:-2] in FF_BASE:
        return "fall"
    if t in FF_BASE:
        return "rise"
    return None


def ecp5_ff_sync_pins(cell):
    """Timed inputs of a TRELLIS_FF: DI, M, CE, and LSR unless it is an asynchronous reset."""
    pins = {"DI", "M", "CE"}
    if str(cell.get("parameters", {}).get("SRMODE", "LSR_OVER_CE")).strip() != "ASYNC":
        pins.add("LSR")
    return pins


def ecp5_mult_registered(cell):
    return any(str(cell.get("parameters", {}).get(k, "NONE")).strip() not in ("NONE", "")
               for k in E_MULT_REG)


def ecp5_dedicated(dtype, dport, stype, sport):
    if dtype == "CCU2C" and dport == "COUT" and stype == "CCU2C" and sport == "CIN":
        return True
    if dtype == "LUT4" and stype == "PFUMX" and sport in ("ALUT", "BLUT"):
        return True
    if dtype == "PFUMX" and stype == "L6MUX21" and sport in ("D0", "D1"):
        return True
    return False


def ecp5_comb_arcs(t, inputs, out, cell):
    if t == "LUT4":
        return [(p, E_LUT) for p in inputs]
    if t in ("PFUMX", "L6MUX21"):
        return [(p, E_MUX) for p in inputs]
    if t == "CCU2C":
        half0 = {"A0", "B0", "C0", "D0"}
        if out == "S0":
            return [(p, E_CY_S if p in half0 else E_CY_S_CI) for p in inputs if p in half0 or p == "CIN"]
        if out == "S1":
            return [(p, E_CY_S_CI if p in ("CIN",) else E_CY_S if p[-1] == "1" else E_CY_IN + E_CY_S_CI)
                    for p in inputs]
        return [(p, E_CY_CI if p == "CIN" else E_CY_IN) for p in inputs]   # COUT
    if t == "MULT18X18D" and not ecp5_mult_registered(cell):
        return [(p, E_MULT) for p in inputs if re.fullmatch(r"(A|B)\d+|SIGNED(A|B)", p)]
    if t == "TRELLIS_DPR16X4" and out == "DO":
        return [(p, E_LUT) for p in inputs if p == "RAD"]
    return None


def dedicated(dtype, dport, stype, sport):
    """Connections on dedicated slice wiring: no general routing delay."""
    if FAMILY == "ecp5":
        return ecp5_dedicated(dtype, dport, stype, sport)
    if dtype == "MUXCY" and dport == "O" and sport == "CI" and stype in ("MUXCY", "XORCY"):
        return True
    if (dtype in LUTS or dtype == "RAM16X1D") and stype == "MUXF5" and sport in ("I0", "I1"):
        return True
    if dtype in LUTS and ((stype == "MUXCY" and sport == "S") or (stype == "XORCY" and sport == "LI")):
        return True
    if dtype in MUXF and stype in MUXF and sport in ("I0", "I1") and int(stype[-1]) == int(dtype[-1]) + 1:
        return True
    return False


def comb_arcs(t, inputs, out, cell=None):
    """(input port, delay) arcs into output port `out` of a combinational cell type, or None."""
    if FAMILY == "ecp5":
        return ecp5_comb_arcs(t, inputs, out, cell or {})
    if t in LUTS or t == "INV":
        return [(p, T_LUT) for p in inputs]
    if t in MUXF:
        return [(p, T_MUXF_S if p == "S" else T_MUXF) for p in inputs]
    if t == "MUXCY":
        return [(p, T_CY_CI if p == "CI" else T_CY_S) for p in inputs]
    if t == "XORCY":
        return [(p, T_XOR) for p in inputs]
    if t == "MULT18X18":
        return [(p, T_MULT) for p in inputs]
    if t == "MULT_AND":
        return [(p, T_LUT) for p in inputs]
    if t == "RAM16X1D" and out in RAM16_READ:
        return [(p, T_LUT) for p in inputs if RAM16_READ[out].fullmatch(p)]
    if t in ("RAM16X1S", "RAM32X1S") and out == "O":
        return [(p, T_LUT) for p in inputs if re.fullmatch(r"A\d", p)]
    return None


class Netlist:
    def __init__(self, mod):
        self.cells = mod["cells"]
        self.ports = mod["ports"]
        self.names = {}
        for name, n in mod["netnames"].items():
            if n.get("hide_name", 0):
                continue
            for i, b in enumerate(n["bits"]):
                if isinstance(b, int):
                    label = name if len(n["bits"]) == 1 else f"{name}[{i}]"
                    old = self.names.get(b)
                    if old is None or len(label) < len(old):
                        self.names[b] = label
        self.driver = {}    # bit -> (cell name, port) or ("<port>", port name)
        for pname, p in mod["ports"].items():
            if p["direction"] in ("input", "inout"):
                for b in p["bits"]:
                    if isinstance(b, int):
                        self.driver.setdefault(b, ("<port>", pname))
        for cname, c in self.cells.items():
            dirs = c.get("port_directions", {})
            for port, bits in c["connections"].items():
                if dirs.get(port) == "output":
                    for b in bits:
                        if isinstance(b, int):
                            self.driver[b] = (cname, port)

    def name(self, b):
        if b in self.names:
            return self.names[b]
        d = self.driver.get(b)
        if d and d[0] != "<port>":
            c = self.cells[d[0]]
            dbits = c["connections"].get("D", [])
            if dbits and isinstance(dbits[0], int) and dbits[0] in self.names:
                return f"{c['type']}(D={self.names[dbits[0]]})"
            return f"{c['type']}.{d[1]}"
        return f"<net {b}>"


def source_of(nl, b):
    """(class, arrival, kind) if bit b is a path start, else None."""
    d = nl.driver.get(b)
    if d is None:
        return ("none", None, "undriven")
    cname, port = d
    if cname == "<port>":
        return ("pad", 0.0, f"pin {port}")
    t = nl.cells[cname]["type"]
    e = ff_edge(t, nl.cells[cname])
    if e:
        return (e, E_CKO if FAMILY == "ecp5" else T_CKO, "register")
    if FAMILY == "ecp5":
        if t == "DP16KD":
            return ("rise", E_BRAM_CKO, "block RAM")
        if t == "MULT18X18D" and ecp5_mult_registered(nl.cells[cname]):
            return ("rise", E_CKO + E_MULT / 2, "registered multiplier")
        return None
    if t in PAD_IN and port == PAD_IN[t]:
        return ("pad", T_IBUF, "input pad")
    if t in CLOCK_CELLS:
        return ("none", None, "clock/DCM")
    if t.startswith("RAMB16"):
        return ("rise", T_BRAM_CKO, "block RAM")
    if t == "MULT18X18S":
        return ("rise", T_CKO + T_MULT / 2, "registered multiplier")
    return None


def analyse(nl, cls):
    """Longest arrival per bit for paths starting at sources of class cls. Returns (arr, pred, info)."""
    arr, pred, levels = {}, {}, {}
    state = {}

    def inputs_of(cname):
        c = nl.cells[cname]
        dirs = c.get("port_directions", {})
        return {p: bits for p, bits in c["connections"].items() if dirs.get(p) == "input"}

    for root in list(nl.driver):
        if root in state:
            continue
        stack = [(root, False)]
        while stack:
            b, done = stack.pop()
            if state.get(b) == 2:
                continue
            src = source_of(nl, b)
            if src is not None:
                c, a, _ = src
                arr[b] = a if c == cls else None
                levels[b] = (0, 0, 0)
                state[b] = 2
                continue
            cname, port = nl.driver[b]
            cell = nl.cells[cname]
            ins = inputs_of(cname)
            arcs = comb_arcs(cell["type"], list(ins), port, cell)
            if arcs is None:
                arr[b], levels[b], state[b] = None, (0, 0, 0), 2
                continue
            if not done:
                if state.get(b) == 1:
                    arr[b], levels[b], state[b] = None, (0, 0, 0), 2   # combinational loop: cut
                    continue
                state[b] = 1
                stack.append((b, True))
                for p, _ in arcs:
                    for ib in ins[p]:
                        if isinstance(ib, int) and state.get(ib) != 2:
                            stack.append((ib, False))
                continue
            best, bp, blev = None, None, (0, 0, 0)
            for p, dly in arcs:
                for ib in ins[p]:
                    if not isinstance(ib, int) or arr.get(ib) is None:
                        continue
                    dd = nl.driver.get(ib)
                    dtype = nl.cells[dd[0]]["type"] if dd and dd[0] != "<port>" else "<port>"
                    net = 0.0 if dedicated(dtype, dd[1] if dd else "", cell["type"], p) else T_NET
                    t = arr[ib] + net + dly
                    if best is None or t > best:
                        lut, cy, mul = levels.get(ib, (0, 0, 0))
                        ty = cell["type"]
                        lut += 1 if (ty in LUTS or ty == "INV" or ty.startswith("RAM16") or ty == "LUT4" or
                                     ty == "TRELLIS_DPR16X4") else 0
                        cy += 1 if ty in ("MUXCY", "XORCY", "CCU2C") else 0
                        mul += 1 if ty in ("MULT18X18", "MULT18X18D") else 0
                        best, bp, blev = t, ib, (lut, cy, mul)
            arr[b], pred[b], levels[b], state[b] = best, bp, blev, 2
    return arr, pred, levels


def sinks(nl):
    """(cell, port, bit, kind, edge) for every timed endpoint."""
    out = []
    for cname, c in nl.cells.items():
        t = c["type"]
        e = ff_edge(t, c)
        for port, bits in c["connections"].items():
            if c.get("port_directions", {}).get(port) != "input":
                continue
            for b in bits:
                if not isinstance(b, int):
                    continue
                if FAMILY == "ecp5":
                    if e and port in ecp5_ff_sync_pins(c):
                        out.append((cname, port, b, "register", e))
                    elif t == "TRELLIS_DPR16X4" and port in ("DI", "WAD", "WRE"):
                        out.append((cname, port, b, "LUT RAM write", "rise"))
                    elif t == "DP16KD" and not port.startswith("CLK"):
                        out.append((cname, port, b, "block RAM", "rise"))
                    elif t == "MULT18X18D" and ecp5_mult_registered(c) and not port.startswith("CLK"):
                        out.append((cname, port, b, "registered multiplier", "rise"))
                    elif t == "ODDRX1F" and port in ("D0", "D1"):
                        out.append((cname, port, b, "IOB DDR register", "fall" if port == "D1" else "rise"))
                    continue
                if e and port in FF_SYNC_PINS:
                    out.append((cname, port, b, "register", e))
                elif t == "RAM16X1D" and port != "WCLK" and not port.startswith("DPRA"):
                    out.append((cname, port, b, "LUT RAM write", "rise"))
                elif t.startswith("RAMB16") and not port.startswith("CLK"):
                    out.append((cname, port, b, "block RAM", "rise"))
                elif t == "MULT18X18S" and port != "C":
                    out.append((cname, port, b, "registered multiplier", "rise"))
                elif t in ("OFDDRRSE", "FDDRRSE") and port in ("D0", "D1", "CE", "R", "S"):
                    out.append((cname, port, b, "IOB DDR register", "fall" if port == "D1" else "rise"))
                elif t in PAD_OUT and port in PAD_OUT[t]:
                    out.append((cname, port, b, "output pad", "pad"))
    if FAMILY == "ecp5":   # no pad cells in a synth_ecp5 netlist: the output ports themselves
        for pname, p in nl.ports.items():
            if p["direction"] in ("output", "inout"):
                for b in p["bits"]:
                    if isinstance(b, int):
                        out.append(("<port>", pname, b, "output pad", "pad"))
    return out


def path_names(nl, pred, b, limit=6):
    chain = []
    while b is not None:
        chain.append(b)
        b = pred.get(b)
    chain.reverse()
    named = [nl.name(x) for x in chain if x in nl.names]
    start = nl.name(chain[0])
    if len(named) > limit:
        named = named[:limit // 2] + ["..."] + named[-(limit // 2):]
    return start, named


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=("xc3s", "ecp5"), default="xc3s",
                    help="xc3s: Spartan-3 netlist of synth_xilinx (default); ecp5: synth_ecp5 netlist")
    ap.add_argument("--part", default="xc3s1000-4fg320")
    ap.add_argument("--top", default="xem3010_top")
    ap.add_argument("--period", type=float, default=40.0, help="clock period in ns (25 MHz: 40)")
    ap.add_argument("--paths", type=int, default=5, help="register-to-register paths to list")
    ap.add_argument("--endpoint", action="append", default=[],
                    help="also print the estimate of the longest path into this cell (e.g. the register that "
                         "ends nextpnr's routed critical path); may be repeated")
    ap.add_argument("netlist")
    a = ap.parse_args()
    global FAMILY
    FAMILY = a.family
    nl_json = json.load(open(a.netlist))
    if a.top not in nl_json["modules"]:
        sys.exit(f"hw_depth: module {a.top} not in {a.netlist}")
    nl = Netlist(nl_json["modules"][a.top])
    speed = re.search(r"-(\d)", a.part)
    grade = speed.group(1) if speed else "?"

    results = []   # (slack, est, req, lev, kind, start, names, endname, cls, edge)
    into = {}      # sink cell -> (est, start, levels) of its longest register-to-register path
    pad_results = []
    snk = sinks(nl)
    for cls in ("rise", "fall", "pad"):
        arr, pred, levels = analyse(nl, cls)
        for cname, port, b, kind, edge in snk:
            if arr.get(b) is None:
                continue
            d = nl.driver.get(b)
            dtype = nl.cells[d[0]]["type"] if d and d[0] != "<port>" else "<port>"
            stype = nl.cells[cname]["type"] if cname != "<port>" else "<port>"
            net = 0.0 if d and dedicated(dtype, d[1], stype, port) else T_NET
            t_su = E_SU if FAMILY == "ecp5" else T_SU
            if edge == "pad" or cls == "pad":
                est = arr[b] + net + (T_OBUF if edge == "pad" and FAMILY != "ecp5" else 0.0 if edge == "pad"
                                      else t_su)
                start, names = path_names(nl, pred, b)
                pad_results.append((est, levels.get(b, (0, 0, 0)), kind, start, names,
                                    f"{stype}.{port}", cls, edge))
                continue
            est = arr[b] + net + t_su
            req = a.period if cls == edge else a.period / 2
            start, names = path_names(nl, pred, b)
            results.append((req - est, est, req, levels.get(b, (0, 0, 0)), kind, start, names,
                            f"{nl.name(b)} -> {stype}.{port}", cls, edge))
            if cname not in into or est > into[cname][0]:
                into[cname] = (est, start, levels.get(b, (0, 0, 0)))

    if FAMILY == "ecp5":
        print("Logic depth / critical path: ESTIMATE by the hw_depth.py method (ECP5 element delays of nextpnr's")
        print(f"speed-grade-6 model, 1 ns per routing connection; clock period {a.period:g} ns = "
              f"{1000.0 / a.period:g} MHz)")
    else:
        print(f"Logic depth / critical path: ESTIMATE (no place and route; delay model in tools/hw_depth.py,")
        print(f"speed grade -4 figures{' (part is -' + grade + ')' if grade != '4' else ''}; clock period "
              f"{a.period:g} ns = {1000.0 / a.period:g} MHz)")
    if not results:
        print("no register-to-register paths found")
        return
    results.sort(key=lambda r: r[0])
    worst = results[0]
    print(f"worst slack: {worst[1]:.1f} ns estimated against {worst[2]:g} ns "
          f"(slack {worst[0]:+.1f} ns): {'meets' if worst[0] >= 0 else 'DOES NOT MEET'} the clock by this "
          f"estimate")
    longest = sorted(results, key=lambda r: -r[1])
    lut_max = max(r[3][0] for r in results)
    print(f"longest register-to-register path: {longest[0][1]:.1f} ns of {longest[0][2]:g} ns; deepest LUT "
          f"chain on any such path: {lut_max} LUT levels")

    def table(title, rows):
        print(title)
        print(f"{'#':>2s} {'est ns':>7s} {'req':>5s} {'slack':>6s} {'LUT':>4s} {'carry':>5s} {'mult':>4s}  path")
        for i, r in enumerate(rows):
            slack, est, req, (lut, cy, mul), kind, start, names, end, cls, edge = r
            edges = "" if cls == edge else f" [{cls}->{edge} edge]"
            print(f"{i + 1:2d} {est:7.1f} {req:5.0f} {slack:+6.1f} {lut:4d} {cy:5d} {mul:4d}  "
                  f"{start} => {end}{edges}")
            if names:
                print(f"{'':33s}via {' | '.join(names)}")

    table(f"longest paths (estimate, LUT = LUT levels, carry = "
          f"{'CCU2C' if FAMILY == 'ecp5' else 'MUXCY/XORCY'} cells, mult = MULT18X18{'D' if FAMILY == 'ecp5' else ''}):",
          longest[:a.paths])
    if worst not in longest[:a.paths]:
        table("smallest slack (half-period paths between rising- and falling-edge registers):", results[:2])
    for ep in a.endpoint:
        if ep in into:
            est, start, (lut, cy, mul) = into[ep]
            print(f"longest path into {ep} (estimate): {est:.1f} ns, {lut} LUT levels, {cy} carry, {mul} mult, "
                  f"from {start}")
        else:
            print(f"longest path into {ep} (estimate): no register-to-register path ends there")
    if pad_results:
        pad_results.sort(key=lambda r: -r[0])
        est, (lut, cy, mul), kind, start, names, end, cls, edge = pad_results[0]
        where = "not constrained in ulx3s.lpf" if FAMILY == "ecp5" else \
            "constrained by OFFSET IN/OUT in xem3010.ucf"
        print(f"longest pin path ({where}, not by the period): "
              f"{est:.1f} ns, {lut} LUT levels: {start} => {end}")


if __name__ == "__main__":
    main()
