#!/usr/bin/env python3
"""Group a `perf report` of a closed loop by part of the loop, per thread.

    perf record -F 999 -o loop.perf target/release/scangen track --duration-ms 100 --sweep none --out /tmp/t
    perf report -i loop.perf --no-children --sort comm,symbol 2>/dev/null | tools/perf_groups.py

Prints the share of all samples per group (self time; inlined code counts for the function it was inlined into:
the SEM's per-sample chain is inlined into Driver::inputs) and per thread (`lockstep-check` is the overlapped
lockstep's checking thread).
"""
import collections
import re
import sys

GROUPS = [
    ("verilated model (eval, nba/ico, shim step)", lambda s: any(k in s for k in ("Vscan_core", "ScCore", "sc_step", "Verilated", "vlbind"))),
    ("lockstep: compare + window history (single) / batch push (overlap)", lambda s: ("Cosim" in s and "::step" in s) or "Lockstep" in s or "Windows" in s),
    ("checking thread loop (overlap: compare + window history)", lambda s: "rust_begin_short_backtrace" in s),
    ("golden model step", lambda s: "Golden" in s),
    ("driver inputs + SEM sample (inlined)", lambda s: "Driver" in s or ("sem_sim" in s and "pose" not in s)),
    ("pattern motion (set_pattern_pose)", lambda s: "pose" in s),
    ("loop, firmware, closures, CoreLoop glue", lambda s: any(k in s for k in ("rig::", "track::", "firmware", "CoreLoop"))),
    ("other (malloc, libm, figures, kernel)", lambda s: True),
]

share = collections.OrderedDict((g, 0.0) for g, _ in GROUPS)
threads = collections.defaultdict(float)
for line in sys.stdin:
    m = re.match(r"\s*([\d.]+)%\s+(\S+)\s+\[.\]\s+(.*)", line)
    if not m:
        continue
    p, comm, sym = float(m.group(1)), m.group(2), m.group(3)
    threads[comm] += p
    for g, test in GROUPS:
        if test(sym):
            share[g] += p
            break
for g, v in share.items():
    print(f"{v:6.1f} %  {g}")
print("threads: " + ", ".join(f"{k} {v:.1f} %" for k, v in sorted(threads.items())))
