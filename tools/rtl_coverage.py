#!/usr/bin/env python3
"""Verilator line + toggle coverage of rtl/*.v: merge, report, and fail on what is neither covered nor waived.

Used by `make coverage-rtl` after a test run of the coverage build (rtl-sim's `coverage` feature writes one
coverage file per RtlCore instance into $SCAN_RTL_COVERAGE_DIR):

    python3 tools/rtl_coverage.py --dat-dir build/coverage-rtl/dat --out build/coverage-rtl

* merges the files with `verilator_coverage -write`, annotates the sources (`--annotate`, build/coverage-rtl/
  annotated/) and writes build/coverage-rtl/report.txt;
* a coverage point is counted over all instances of a module (a line of sync_fifo.v is covered when any of the
  three FIFOs executed it); line points (statement blocks and branches) are grouped by source line, toggle
  points by signal;
* every uncovered line and every signal with an untoggled bit must have an entry in the waiver file
  (tools/rtl_coverage_waivers.txt), else the exit status is 1. Entries are keyed by file and source text (line
  numbers move), so an entry reads

      line   rtl/beam_engine.v | <the source line, stripped> | <reason>
      toggle rtl/cog_unit.v    | <signal name>[, or signal[hi:lo]] | <reason>

  Waivers that no longer match an uncovered item are listed as stale (not an error: new stimulus may reach them).
"""

import argparse
import collections
import glob
import os
import re
import subprocess
import sys


def parse_dat(path):
    """Yield (fields dict, count) for every point of a Verilator coverage data file."""
    with open(path, encoding="latin-1") as f:
        for line in f:
            if not line.startswith("C '"):
                continue
            key, _, count = line.rstrip("\n").rpartition("' ")
            key = key[3:]
            fields = {}
            for kv in key.split("\x01"):
                if "\x02" in kv:
                    k, v = kv.split("\x02", 1)
                    fields[k] = v
            yield fields, int(count)


def rel(path, root):
    p = os.path.normpath(path)
    if os.path.isabs(p):
        try:
            p = os.path.relpath(p, root)
        except ValueError:
            pass
    return p


def load_waivers(path):
    waivers = []
    if not os.path.exists(path):
        return waivers
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = [p.strip() for p in s.split("|")]
            head = parts[0].split()
            if len(parts) != 3 or len(head) != 2 or head[0] not in ("line", "toggle") or not parts[2]:
                sys.exit(f"{path}:{n}: expected `line|toggle FILE | TEXT-or-SIGNAL | REASON`, got: {s}")
            waivers.append({"kind": head[0], "file": head[1], "what": parts[1], "reason": parts[2], "at": n})
    return waivers


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dat-dir", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--waivers", default="tools/rtl_coverage_waivers.txt")
    ap.add_argument("--root", default=".")
    a = ap.parse_args()
    root = os.path.abspath(a.root)
    files = sorted(glob.glob(os.path.join(a.dat_dir, "*.dat")))
    if not files:
        sys.exit(f"rtl_coverage: no coverage files in {a.dat_dir} (did the coverage build run any test?)")
    os.makedirs(a.out, exist_ok=True)
    merged = os.path.join(a.out, "merged.dat")
    subprocess.run(["verilator_coverage", "-write", merged] + files, check=True, stdout=subprocess.DEVNULL)
    ann = os.path.join(a.out, "annotated")
    r = subprocess.run(["verilator_coverage", "--annotate", ann, "--annotate-min", "1", merged],
                       check=True, capture_output=True, text=True)
    total_line = (r.stdout.strip().splitlines() or ["?"])[-1]

    # (file, line) -> [count of each line point]; (file, signal) -> {bit: count}
    lines = collections.defaultdict(lambda: collections.defaultdict(int))
    toggles = collections.defaultdict(lambda: collections.defaultdict(int))
    for fields, count in parse_dat(merged):
        page = fields.get("page", "")
        f = rel(fields.get("f", "?"), root)
        if page.startswith("v_toggle/"):
            sig = fields.get("o", "?")
            m = re.match(r"^(.*?)(\[(\d+)\])?(:.*)?$", sig)
            base, bit = (m.group(1), m.group(3) or "0") if m else (sig, "0")
            toggles[(f, base)][bit + (m.group(4) or "" if m else "")] += count
        elif page.startswith("v_line/") or page.startswith("v_branch/"):
            # Points of the same statement in different instances share file, line and comment: sum them.
            lines[(f, int(fields.get("l", "0")))][fields.get("o", "") + "@" + fields.get("n", "")] += count

    src_cache = {}

    def src(f, n):
        if f not in src_cache:
            try:
                with open(os.path.join(root, f), encoding="utf-8") as h:
                    src_cache[f] = h.read().splitlines()
            except OSError:
                src_cache[f] = []
        t = src_cache[f]
        return t[n - 1].strip() if 0 < n <= len(t) else "?"

    line_pts = [(k, p, c) for k, pts in lines.items() for p, c in pts.items()]
    tog_pts = [(k, b, c) for k, bits in toggles.items() for b, c in bits.items()]
    lcov = sum(1 for *_, c in line_pts if c > 0)
    tcov = sum(1 for *_, c in tog_pts if c > 0)
    unc_lines = sorted(k for k, pts in lines.items() if any(c == 0 for c in pts.values()))
    unc_sigs = sorted(k for k, bits in toggles.items() if any(c == 0 for c in bits.values()))

    waivers = load_waivers(a.waivers)
    used = set()

    def waiver(kind, f, what, bits=None):
        # A toggle waiver may name bits, `sig[47:41]` or `sig[3]`: it then covers only those.
        for i, w in enumerate(waivers):
            if w["kind"] != kind or w["file"] != f:
                continue
            m = re.match(r"^(.*?)\[(\d+)(?::(\d+))?\]$", w["what"])
            if kind == "toggle" and m:
                hi, lo = int(m.group(2)), int(m.group(3) or m.group(2))
                lo, hi = min(lo, hi), max(lo, hi)
                if m.group(1) == what and all(lo <= int(re.match(r"\d+", b).group()) <= hi for b in bits):
                    used.add(i)
                    return w
            elif w["what"] == what:
                used.add(i)
                return w
        return None

    out = []
    pct = lambda c, n: 100.0 * c / n if n else 100.0
    out.append("RTL coverage (Verilator --coverage-line --coverage-toggle), all instances of a module merged")
    out.append(f"  coverage files merged: {len(files)}")
    out.append(f"  line points:   {lcov}/{len(line_pts)} = {pct(lcov, len(line_pts)):.1f} %")
    out.append(f"  toggle points: {tcov}/{len(tog_pts)} = {pct(tcov, len(tog_pts)):.1f} %")
    out.append(f"  verilator_coverage: {total_line}")
    out.append("")
    bad = 0
    out.append(f"Uncovered lines ({len(unc_lines)}):")
    for f, n in unc_lines:
        text = src(f, n)
        w = waiver("line", f, text)
        miss = [p.split("@")[0] or "block" for p, c in lines[(f, n)].items() if c == 0]
        if w:
            out.append(f"  waived  {f}:{n}: {text}   [{', '.join(miss)}]\n          reason: {w['reason']}")
        else:
            bad += 1
            out.append(f"  NOT JUSTIFIED  {f}:{n}: {text}   [{', '.join(miss)}]")
            out.append(f"          waiver entry: line {f} | {text} | <reason>")
    out.append("")
    out.append(f"Signals with untoggled bits ({len(unc_sigs)}):")
    for f, s in unc_sigs:
        bits = sorted((b for b, c in toggles[(f, s)].items() if c == 0), key=lambda b: (len(b), b))
        w = waiver("toggle", f, s, bits)
        shown = ", ".join(bits[:12]) + (f", ... ({len(bits)} in all)" if len(bits) > 12 else "")
        if w:
            out.append(f"  waived  {f}: {s} [{shown}]\n          reason: {w['reason']}")
        else:
            bad += 1
            out.append(f"  NOT JUSTIFIED  {f}: {s}  untoggled: {shown}")
            out.append(f"          waiver entry: toggle {f} | {s} | <reason>")
    stale = [w for i, w in enumerate(waivers) if i not in used]
    if stale:
        out.append("")
        out.append(f"Stale waivers (the item is covered now; remove them): {len(stale)}")
        for w in stale:
            out.append(f"  {a.waivers}:{w['at']}: {w['kind']} {w['file']} | {w['what']}")
    out.append("")
    out.append(f"Result: {'FAIL' if bad else 'OK'}: {bad} uncovered item(s) without a waiver")
    report = "\n".join(out) + "\n"
    with open(os.path.join(a.out, "report.txt"), "w", encoding="utf-8") as h:
        h.write(report)
    print(report, end="")
    print(f"(report: {os.path.join(a.out, 'report.txt')}, annotated sources: {ann})")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
