#!/usr/bin/env python3
"""Mutation check of the testbench: each mutant is a copy of rtl/ with one deliberate bug. The lockstep
test-suite must fail on every mutant, and its report must name the first divergent cycle (or a hand-derived
expectation must catch it). Run: python3 tools/mutants.py [name ...]  (default: all)

Each mutant rebuilds the Verilator model (SCAN_RTL_DIR points rtl-sim at the copy) in a separate target
directory, so the normal build is not disturbed.
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# name: (file, exact text, replacement, what it breaks)
MUTANTS = {
    "threshold-off-by-one": (
        "cog_unit.v",
        "(p >= s_thr_q) ? (p - s_thr_q)",
        "(p >= s_thr_q - 14'd1) ? (p - s_thr_q)",
        "threshold compare one LSB low",
    ),
    "dropped-accumulator-step": (
        "beam_engine.v",
        "pos_x_d = step_x;",
        "pos_x_d = (pos_x_q[9:0] == 10'h155) ? pos_x_q : step_x;",
        "x accumulator skips a step when its low bits hit a pattern",
    ),
    "truncated-sum": (
        "cog_unit.v",
        "sw_d   = (first2 ? 41'd0 : sw_q) + {13'd0, m2_q};",
        "sw_d   = ((first2 ? 41'd0 : sw_q) + {13'd0, m2_q}) & 41'h000_FFFF_FFFF;",
        "s_w truncated to 32 bits",
    ),
    "wrong-beam-delay": (
        "sample_delay.v",
        "wire [5:0]     rd  = wr_q - delay_i;",
        "wire [5:0]     rd  = wr_q - delay_i + 6'd1;",
        "delay line reads one sample late",
    ),
}


def run(name):
    fname, old, new, what = MUTANTS[name]
    tmp = tempfile.mkdtemp(prefix=f"mutant-{name}-")
    rtl = os.path.join(tmp, "rtl")
    shutil.copytree(os.path.join(ROOT, "rtl"), rtl)
    path = os.path.join(rtl, fname)
    src = open(path).read()
    if src.count(old) != 1:
        print(f"[{name}] ERROR: pattern not found exactly once in rtl/{fname}: {old!r} (update tools/mutants.py)")
        return False
    open(path, "w").write(src.replace(old, new))
    env = dict(os.environ)
    env["SCAN_RTL_DIR"] = rtl
    env["PROPTEST_DISABLE_FAILURE_PERSISTENCE"] = "1"  # mutant failures are not regressions of the real RTL
    env["CARGO_TARGET_DIR"] = os.path.join(ROOT, "target", "mutants")
    cmd = ["cargo", "test", "--release", "-p", "scan-testbench", "--test", "directed", "--test", "random",
           "--test", "props", "--no-fail-fast"]
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    out = p.stdout + p.stderr
    shutil.rmtree(tmp, ignore_errors=True)
    failed = re.findall(r"^test (\S+) \.\.\. FAILED", out, re.M)
    first = re.search(r"first divergence: cycle \d+ port \S+: rtl = .*", out)
    if p.returncode == 0 or not failed:
        print(f"[{name}] SURVIVED ({what}): the test-suite passed on a broken RTL")
        return False
    print(f"[{name}] killed ({what}): {len(failed)} failing tests, e.g. {', '.join(failed[:4])}")
    if first:
        print(f"    {first.group(0)}")
        rep = re.search(r"replay: .*", out)
        if rep:
            print(f"    {rep.group(0)}")
    return True


def main():
    names = sys.argv[1:] or list(MUTANTS)
    bad = [n for n in names if n not in MUTANTS]
    if bad:
        sys.exit(f"unknown mutant(s) {bad}; known: {', '.join(MUTANTS)}")
    results = [run(n) for n in names]
    print(f"mutants killed: {sum(results)}/{len(results)}")
    sys.exit(0 if all(results) else 1)


if __name__ == "__main__":
    main()
