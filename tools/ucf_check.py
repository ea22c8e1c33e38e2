#!/usr/bin/env python3
"""Consistency check of a UCF against the synthesised top's ports (no ISE needed).

Usage: ucf_check.py rtl/board/xem3010.ucf build/hw/xem3010_top.json [--top xem3010_top]

Checks that every top-level port bit has exactly one LOC, that no LOC names a port bit the top does not have,
that no package pin is used twice and that every LOC is a well-formed FG320 ball name (rows A..V without I, O,
Q, S; columns 1..18). Whether a ball is a user I/O (and not a supply, configuration or JTAG ball) is NOT
checked: that needs the DS099 pinout tables or ISE (ngdbuild/map reject such a LOC). Exit 1 on any error.
"""
import argparse
import json
import re
import sys

FG320_ROWS = "ABCDEFGHJKLMNPRTUV"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ucf")
    ap.add_argument("netlist")
    ap.add_argument("--top", default="xem3010_top")
    a = ap.parse_args()

    mod = json.load(open(a.netlist))["modules"][a.top]
    want = set()
    for name, p in mod["ports"].items():
        n = len(p["bits"])
        want |= {name} if n == 1 else {f"{name}<{i}>" for i in range(n)}

    text = re.sub(r"#.*", "", open(a.ucf).read())
    locs = {}
    errors = []
    for stmt in text.split(";"):
        m = re.search(r'\bNET\s+"([^"]+)"\s*(.*)', stmt, re.S)
        if not m:
            continue
        net, rest = m.group(1).replace("[", "<").replace("]", ">"), m.group(2)
        lm = re.search(r'\bLOC\s*=\s*"?([A-Za-z0-9]+)"?', rest)
        if not lm:
            continue
        pin = lm.group(1).upper()
        if not re.fullmatch(rf"[{FG320_ROWS}]([1-9]|1[0-8])", pin):
            errors.append(f"{net}: LOC {pin} is not an FG320 ball name")
        if net in locs:
            errors.append(f"{net}: more than one LOC ({locs[net]}, {pin})")
        locs[net] = pin

    for net in sorted(set(locs) - want):
        errors.append(f"{net}: LOC for a port bit the top does not have")
    for net in sorted(want - set(locs)):
        errors.append(f"{net}: port bit without a LOC")
    by_pin = {}
    for net, pin in locs.items():
        by_pin.setdefault(pin, []).append(net)
    for pin, nets in sorted(by_pin.items()):
        if len(nets) > 1:
            errors.append(f"pin {pin} used by {', '.join(sorted(nets))}")

    print(f"UCF check ({a.ucf} against the ports of {a.top}): {len(want)} port bits, {len(locs)} LOCs, "
          f"{len(by_pin)} distinct pins")
    for e in errors:
        print(f"ERROR: {e}")
    if not errors:
        print("UCF check: OK (pin names well-formed and complete; whether each ball is a user I/O is checked "
              "only by ISE)")
    sys.exit(1 if errors else 0)


if __name__ == "__main__":
    main()
