#!/usr/bin/env python3
"""Consistency check of an LPF against the synthesised top's ports (before nextpnr).

Usage: lpf_check.py rtl/board_ecp5/ulx3s.lpf build/ecp5/ulx3s_top.json [--top ulx3s_top]

Checks that every top-level port bit has exactly one LOCATE ... SITE and one IOBUF with an IO_TYPE, that no
LOCATE names a port bit the top does not have, that no ball is used twice and that every site is a well-formed
CABGA381 ball name (rows A..Y without I, O, Q, S, X; columns 1..20). Whether a ball is a user I/O of the package
is checked by nextpnr (it rejects such a site). Exit 1 on any error.
"""
import argparse
import json
import re
import sys

ROWS = "ABCDEFGHJKLMNPRTUVWY"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lpf")
    ap.add_argument("netlist")
    ap.add_argument("--top", default="ulx3s_top")
    a = ap.parse_args()

    mod = json.load(open(a.netlist))["modules"][a.top]
    want = set()
    for name, p in mod["ports"].items():
        n = len(p["bits"])
        want |= {name} if n == 1 else {f"{name}[{i}]" for i in range(n)}

    text = re.sub(r"#.*", "", open(a.lpf).read())
    sites, iobuf, errors = {}, {}, []
    for stmt in text.split(";"):
        m = re.search(r'\bLOCATE\s+COMP\s+"([^"]+)"\s+SITE\s+"([^"]+)"', stmt)
        if m:
            port, site = m.groups()
            if port in sites:
                errors.append(f"{port}: LOCATE given twice ({sites[port]}, {site})")
            sites[port] = site
            if not re.fullmatch(rf"[{ROWS}](\d{{1,2}})", site) or not 1 <= int(site[1:]) <= 20:
                errors.append(f"{port}: site '{site}' is not a CABGA381 ball (rows {ROWS}, columns 1..20)")
        m = re.search(r'\bIOBUF\s+PORT\s+"([^"]+)"(.*)', stmt, re.S)
        if m:
            port, rest = m.groups()
            if port in iobuf:
                errors.append(f"{port}: IOBUF given twice")
            iobuf[port] = re.search(r"\bIO_TYPE\s*=\s*(\w+)", rest)
    for p in sorted(want - set(sites)):
        errors.append(f"{p}: no LOCATE (port bit of {a.top} without a pin)")
    for p in sorted(set(sites) - want):
        errors.append(f"{p}: LOCATE for a port bit {a.top} does not have")
    for p in sorted(want):
        if iobuf.get(p) is None:
            errors.append(f"{p}: no IOBUF with IO_TYPE")
    used = {}
    for p, s in sites.items():
        used.setdefault(s, []).append(p)
    for s, ps in sorted(used.items()):
        if len(ps) > 1:
            errors.append(f"ball {s} used by {', '.join(sorted(ps))}")
    if errors:
        print(f"lpf_check: {a.lpf}: {len(errors)} error(s)")
        for e in errors:
            print(f"  {e}")
        sys.exit(1)
    print(f"lpf_check: {a.lpf}: {len(want)} port bits, each with one site and an IO_TYPE, no ball used twice")


if __name__ == "__main__":
    main()
