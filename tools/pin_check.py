#!/usr/bin/env python3
"""Consistency check of a pin-constraint file against the synthesised top's ports: one checker, two parsers.

Usage: pin_check.py {ucf|lpf} CONSTRAINTS NETLIST.json [--top TOP]
  (tools/ucf_check.py and tools/lpf_check.py are this checker with the format fixed.)

Both formats: every top-level port bit has exactly one pin, no pin names a port bit the top does not have, no
package ball is used twice and every ball name is well-formed for the package.
* ucf (XEM3010, FG320): NET "x<i>" LOC = "B"; balls rows A..V without I, O, Q, S, columns 1..18. Whether a ball
  is a user I/O (and not a supply, configuration or JTAG ball) is NOT checked: that needs the DS099 pinout tables
  or ISE (ngdbuild/map reject such a LOC).
* lpf (ULX3S, CABGA381): LOCATE COMP "x[i]" SITE "B"; and each port bit also needs an IOBUF with an IO_TYPE;
  balls rows A..Y without I, O, Q, S, X, columns 1..20. Whether a ball is a user I/O is checked by nextpnr.
Exit 1 on any error.
"""
import argparse
import json
import re
import sys


def parse_ucf(text):
    """(pins {bit: [balls]}, iobuf None) from a UCF; bit names as `name<i>`."""
    pins = {}
    for stmt in text.split(";"):
        m = re.search(r'\bNET\s+"([^"]+)"\s*(.*)', stmt, re.S)
        if not m:
            continue
        net, rest = m.group(1).replace("[", "<").replace("]", ">"), m.group(2)
        lm = re.search(r'\bLOC\s*=\s*"?([A-Za-z0-9]+)"?', rest)
        if lm:
            pins.setdefault(net, []).append(lm.group(1).upper())
    return pins, None


def parse_lpf(text):
    """(pins {bit: [balls]}, iobuf {bit: [has IO_TYPE]}) from an LPF; bit names as `name[i]`."""
    pins, iobuf = {}, {}
    for stmt in text.split(";"):
        m = re.search(r'\bLOCATE\s+COMP\s+"([^"]+)"\s+SITE\s+"([^"]+)"', stmt)
        if m:
            pins.setdefault(m.group(1), []).append(m.group(2))
        m = re.search(r'\bIOBUF\s+PORT\s+"([^"]+)"(.*)', stmt, re.S)
        if m:
            iobuf.setdefault(m.group(1), []).append(re.search(r"\bIO_TYPE\s*=\s*(\w+)", m.group(2)) is not None)
    return pins, iobuf


FORMATS = {
    # format: (parser, bit name pattern, ball rows, max column, package, default top)
    "ucf": (parse_ucf, "{}<{}>", "ABCDEFGHJKLMNPRTUV", 18, "FG320", "xem3010_top"),
    "lpf": (parse_lpf, "{}[{}]", "ABCDEFGHJKLMNPRTUVWY", 20, "CABGA381", "ulx3s_top"),
}


def check(fmt, constraints, netlist, top):
    parse, bitname, rows, cols, package, _ = FORMATS[fmt]
    mod = json.load(open(netlist))["modules"][top]
    want = set()
    for name, p in mod["ports"].items():
        n = len(p["bits"])
        want |= {name} if n == 1 else {bitname.format(name, i) for i in range(n)}
    pins, iobuf = parse(re.sub(r"#.*", "", open(constraints).read()))
    errors = []
    for bit, balls in sorted(pins.items()):
        for ball in balls:
            m = re.fullmatch(rf"[{rows}](\d{{1,2}})", ball)
            if not m or not 1 <= int(m.group(1)) <= cols:
                errors.append(f"{bit}: pin {ball} is not a {package} ball (rows {rows}, columns 1..{cols})")
        if len(balls) > 1:
            errors.append(f"{bit}: more than one pin ({', '.join(balls)})")
    for bit in sorted(set(pins) - want):
        errors.append(f"{bit}: pin for a port bit {top} does not have")
    for bit in sorted(want - set(pins)):
        errors.append(f"{bit}: port bit of {top} without a pin")
    if iobuf is not None:
        for bit in sorted(want):
            if not any(iobuf.get(bit, [])):
                errors.append(f"{bit}: no IOBUF with IO_TYPE")
            if len(iobuf.get(bit, [])) > 1:
                errors.append(f"{bit}: IOBUF given twice")
    used = {}
    for bit, balls in pins.items():
        used.setdefault(balls[0], []).append(bit)
    for ball, bits in sorted(used.items()):
        if len(bits) > 1:
            errors.append(f"ball {ball} used by {', '.join(sorted(bits))}")
    print(f"pin check ({fmt}, {constraints} against the ports of {top}): {len(want)} port bits, {len(pins)} pins, "
          f"{len(used)} distinct balls")
    for e in errors:
        print(f"ERROR: {e}")
    if not errors:
        print(f"pin check: OK (pin names well-formed and complete; whether each ball is a user I/O is checked only "
              f"by {'ISE' if fmt == 'ucf' else 'nextpnr'})")
    return 1 if errors else 0


def main(fmt=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    if fmt is None:
        ap.add_argument("format", choices=sorted(FORMATS))
    ap.add_argument("constraints")
    ap.add_argument("netlist")
    ap.add_argument("--top")
    a = ap.parse_args()
    fmt = fmt or a.format
    sys.exit(check(fmt, a.constraints, a.netlist, a.top or FORMATS[fmt][5]))


if __name__ == "__main__":
    main()
