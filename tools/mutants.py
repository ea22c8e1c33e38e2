#!/usr/bin/env python3
"""Mutation campaign over the RTL: every mutant is a copy of rtl/ with one operator mutation (tools/mutants/
genmut.py lists the operators); the RTL-facing test suite must fail on it.

  python3 tools/mutants.py list   [--files F..] [--ops O..] [--core-only]        mutants and counts per file/op
  python3 tools/mutants.py show   ID..                                           the mutated line of each
  python3 tools/mutants.py run    [--sample K --seed S] [--shard k/n] [--jobs J] [--only ID..] [--files ..]
                                  [--ops ..] [--report PATH] [--resume] [--opt N] [--no-incremental]
                                  [--icarus-tb first|last|off] [--workers PREFIX] [--timeout-factor F]
  python3 tools/mutants.py merge  REPORT.. [--out PATH]                           one summary from shard reports
  python3 tools/mutants.py ci                                                    the fixed CI subset (make test)

Per mutant (status in the report):
  1. STILLBORN  `verilator --lint-only` (build flags: -Wno-fatal -Wno-lint -Wno-style) or the Icarus elaboration
                rejects the copy, or the Verilator model does not compile;
  2. then the tests, fastest-killing first, stopping at the first failing binary:
       stage icarus-tb  the Verilog testbenches (make sim-core, make sim-board) under Icarus, no cargo build;
       stage directed   scan-testbench --test directed and --test mutants_kill;
       stage testbench  every other scan-testbench test binary (props, random, props_xform, icarus, harness, ...);
       stage rtl-sim    the rtl-sim tests;  stage apps  scan-experiments and scangen (every test binary of each);
     KILLED (the killing binary and test are recorded), TIMEOUT (a binary ran over its time limit: a hang is
     detected, counted as killed in the kill rate and listed separately), SURVIVED (all passed).
  rtl/board/*.v is not driven by the Rust suite: its mutants are tested by the board testbench (sim-board) only.

Builds: one CARGO_TARGET_DIR per worker (target/mutants/w<j>, seeded from target/release), SCAN_RTL_DIR at the
copy, CXX=tools/mutants/cxx_cache.py (caches the Verilator runtime objects, -O<--opt> for the model), incremental
Rust builds, everything under `nice -n 10`. Reports: build/mutants/*.json (written after every mutant, so
--resume continues a broken run). Mutant ids and the sharding are deterministic: see genmut.py and --shard.
"""
import argparse
import glob
import hashlib
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import threading
import time
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools", "mutants"))
import genmut  # noqa: E402

TOOL_VERSION = 1
REPORT_DIR = os.path.join(ROOT, "build", "mutants")
EQUIV_FILE = os.path.join(ROOT, "tools", "mutants", "equivalent.toml")
CXX_WRAPPER = os.path.join(ROOT, "tools", "mutants", "cxx_cache.py")
LINT_VLT = "lint.vlt"

# Test binaries in the order they are run inside a stage (measured fastest-killing first); binaries a stage builds
# that are not listed here (new test files) run after these, sorted by name, so nothing is ever left out.
STAGES = [
    ("directed", ["-p", "scan-testbench", "--test", "directed", "--test", "mutants_kill", "--test", "refine"],
     ["directed", "mutants_kill", "refine"]),
    ("testbench", ["-p", "scan-testbench", "--tests"],
     ["props", "random", "props_xform", "harness", "scan_testbench", "icarus"]),
    ("rtl-sim", ["-p", "rtl-sim", "--tests"], ["binding", "rtl_sim"]),
    ("apps", ["-p", "scan-experiments", "-p", "scangen", "--tests"],
     ["cli", "rotate_cli", "square_cli", "scangen", "scan_experiments", "rotate", "experiments", "square"]),
]
# Packages whose tests run the RTL: checked against `cargo metadata` (every package that depends on rtl-sim).
STAGE_PACKAGES = {"scan-testbench", "rtl-sim", "scan-experiments", "scangen"}

# The fixed CI subset (`make test`): chosen to span files and operators, each killed early (Icarus testbench or the
# directed tests). Matched by file + hash (ids survive edits elsewhere in the file). CI fails if one survives, is
# stillborn or is no longer generated.
CI_MUTANTS = [
    "rtl/beam_engine.v:191:39:arith:0:2cb9f00a",    # N-1 computed as N+1
    "rtl/beam_engine.v:153:21:stuck0:0:392a3c25",   # the engine never steps
    "rtl/beam_engine.v:140:21:stuck1:0:71fff4f4",   # IDLE loads without a valid task
    "rtl/beam_xform.v:88:39:rel:0:68f0a5b2",        # offset register rule inverted
    "rtl/beam_engine.v:92:58:const:2:e73031e2",     # N = 16385 no longer a bad task
    "rtl/cog_unit.v:108:34:inv:0:5c219743",         # pixels pushed only into a full FIFO
    "rtl/sample_delay.v:42:11:width:0:6aed55a9",    # delay-line read address one bit short
    "rtl/sample_delay.v:51:13:stuck0:0:433f6f81",   # a DELAY write never restarts the age count
    "rtl/scan_core.v:339:63:rel:0:02ee2f12",        # busy inverted for lines in flight
    "rtl/status_regs.v:64:50:rel:0:4a8fa93b",       # ERR_CLEAR decoded at every other address
    "rtl/sync_fifo.v:72:13:delete:0:378b97d1",      # write pointer never advances
    "rtl/board/host_tx.v:89:24:inv:0:f256693b",     # status packet picked while sending
    "rtl/refine_unit.v:85:17:stuck0:0:aca5adf8",    # REF_CFG never taken: refinement never enabled
    "rtl/refine_unit.v:92:22:stuck0:0:6ea0a01a",    # REF_TDATA does not advance TADDR: template all at entry 0
]


def log(msg):
    print(msg, flush=True)


# ------------------------------------------------------------------------------------------------ mutant set
def rtl_files(core_only=False):
    files = sorted(glob.glob(os.path.join(ROOT, "rtl", "*.v")))
    if not core_only:
        files += sorted(glob.glob(os.path.join(ROOT, "rtl", "board", "*.v")))
    return [os.path.relpath(f, ROOT) for f in files]


def rtl_hash():
    h = hashlib.sha256()
    for f in sorted(glob.glob(os.path.join(ROOT, "rtl", "**", "*"), recursive=True)):
        if os.path.isfile(f):
            h.update(os.path.relpath(f, ROOT).encode() + b"\0" + open(f, "rb").read())
    return h.hexdigest()[:16]


def all_mutants(files=None, ops=None, core_only=False):
    out = []
    for rel in rtl_files(core_only):
        if files and not any(f in rel for f in files):
            continue
        src = open(os.path.join(ROOT, rel)).read()
        for m in genmut.mutants_of(rel, src):
            if ops and m["op"] not in ops:
                continue
            out.append(m)
    return out


def key_of(mid):
    """file + hash: the part of an id that survives edits elsewhere in the file."""
    parts = mid.split(":")
    return parts[0] + ":" + parts[-1]


def select(ms, only=None, sample=None, seed=0, shard=None):
    if only:
        want = {key_of(i): i for i in only}
        got = [m for m in ms if key_of(m["id"]) in want]
        missing = set(want) - {key_of(m["id"]) for m in got}
        if missing:
            sys.exit(f"mutants: error: not generated from the current rtl/: {', '.join(sorted(want[k] for k in missing))}")
        ms = got
    if sample is not None:
        if sample < 1:
            sys.exit("mutants: error: --sample must be >= 1")
        ms = sorted(ms, key=lambda m: hashlib.sha256(f"{seed}:{key_of(m['id'])}".encode()).hexdigest())[:sample]
        ms.sort(key=lambda m: (m["file"], m["start"], m["op"], m["k"]))
    if shard is not None:
        k, n = shard
        order = sorted(ms, key=lambda m: hashlib.sha256(key_of(m["id"]).encode()).hexdigest())
        mine = {m["id"] for i, m in enumerate(order) if i % n == k - 1}
        ms = [m for m in ms if m["id"] in mine]
    return ms


def check_stage_packages():
    """Every workspace package that depends on rtl-sim (directly or through another package) runs the RTL in its
    tests: STAGES must build each of them, or a new test crate would silently be left out of the campaign."""
    out = subprocess.run(["cargo", "metadata", "--format-version", "1", "--no-deps", "--offline"], cwd=ROOT,
                         capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"mutants: error: cargo metadata failed: {out.stderr.strip()[-500:]}")
    deps = {p["name"]: {d["name"] for d in p["dependencies"] if d["kind"] in (None, "dev")}
            for p in json.loads(out.stdout)["packages"]}
    rtl = {"rtl-sim"}
    while True:
        more = {n for n, ds in deps.items() if ds & rtl} - rtl
        if not more:
            break
        rtl |= more
    if rtl != STAGE_PACKAGES:
        sys.exit(f"mutants: error: the packages whose tests run the RTL are {sorted(rtl)}, but STAGES in "
                 f"tools/mutants.py builds {sorted(STAGE_PACKAGES)}: add the new package to a stage")


def parse_shard(s):
    try:
        k, n = (int(x) for x in s.split("/"))
    except ValueError:
        sys.exit(f"mutants: error: --shard {s!r}: expected k/n with integers, 1 <= k <= n")
    if n < 1 or not 1 <= k <= n:
        sys.exit(f"mutants: error: --shard {s!r}: k must be in 1..n (1-based; Slurm: --array=1-N, "
                 "--shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT)")
    return k, n


# ------------------------------------------------------------------------------------------------ processes
def run_proc(cmd, cwd, env, timeout, log_path=None):
    """Run under nice in its own process group; returns (rc or None on timeout, output tail, seconds)."""
    t0 = time.time()
    p = subprocess.Popen(["nice", "-n", "10"] + cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, start_new_session=True)
    chunks = []
    size = [0]

    def reader():
        for line in p.stdout:
            chunks.append(line)
            size[0] += len(line)
            while size[0] > 2_000_000 and len(chunks) > 1:   # keep a bounded tail
                size[0] -= len(chunks.pop(0))

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    try:
        rc = p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        rc = None
    th.join(timeout=10)
    out = b"".join(chunks).decode(errors="replace")
    if log_path:
        with open(log_path, "w") as f:
            f.write(out)
    return rc, out, time.time() - t0


def failed_tests(out):
    return [ln.split()[1] for ln in out.splitlines() if ln.startswith("test ") and ln.rstrip().endswith("FAILED")]


# ------------------------------------------------------------------------------------------------ worker
class Worker:
    def __init__(self, j, opt, incremental, timeouts, name=None, icarus_tb="first", prefix="w"):
        self.j = j
        self.icarus_tb = icarus_tb
        self.name = name or f"{prefix}{j}"
        self.dir = os.path.join(REPORT_DIR, "work", self.name)
        self.rtl = os.path.join(self.dir, "rtl")
        self.target = os.path.join(ROOT, "target", "mutants", self.name)
        self.opt = opt
        self.incremental = incremental
        self.timeouts = timeouts   # binary name -> seconds
        os.makedirs(self.dir, exist_ok=True)
        if not os.path.isdir(os.path.join(self.target, "release")):
            # Seed from worker 0 (same settings, so only rtl-sim and its dependents rebuild), else from the normal
            # build (registry crates are reused; workspace crates rebuild once with the mutant settings).
            src = os.path.join(ROOT, "target", "mutants", "w0", "release")
            if self.name in ("w0", "ci") or not os.path.isdir(src):
                src = os.path.join(ROOT, "target", "release")
            os.makedirs(self.target, exist_ok=True)
            if os.path.isdir(src):
                log(f"[{self.name}] seeding {os.path.relpath(self.target, ROOT)} from {os.path.relpath(src, ROOT)}")
                subprocess.run(["cp", "-a", src, os.path.join(self.target, "release")], check=True)

    def env(self):
        e = dict(os.environ)
        e.update({
            "SCAN_RTL_DIR": self.rtl,
            "CARGO_TARGET_DIR": self.target,
            "CXX": CXX_WRAPPER,
            "MUTANTS_REAL_CXX": os.environ.get("CXX", "c++"),
            "MUTANTS_CXX_CACHE": os.path.join(ROOT, "target", "mutants", "cxx-cache"),
            "PROPTEST_DISABLE_FAILURE_PERSISTENCE": "1",   # a mutant's failure is no regression of the real RTL
            "RUST_BACKTRACE": "0",
        })
        if self.opt:
            e["MUTANTS_CXX_OPT"] = str(self.opt)
        if self.incremental:
            e["CARGO_PROFILE_RELEASE_INCREMENTAL"] = "true"
        return e

    def prepare(self, m):
        shutil.rmtree(self.rtl, ignore_errors=True)
        shutil.copytree(os.path.join(ROOT, "rtl"), self.rtl)
        if m is not None:
            path = os.path.join(self.rtl, os.path.relpath(m["file"], "rtl"))
            src = open(path).read()
            if src[m["start"]:m["end"]] != m["orig"]:
                raise RuntimeError(f"{m['id']}: source changed under the mutant")
            with open(path, "w") as f:
                f.write(genmut.apply(src, m))
        shutil.rmtree(os.path.join(self.target, "lockstep"), ignore_errors=True)   # mismatch VCDs of the last one

    def core_files(self):
        return sorted(glob.glob(os.path.join(self.rtl, "*.v")))

    def board_files(self):
        # The XEM3010 top instantiates the CAN node (rtl/can/can_tx.v, issue 13 part 5).
        return (sorted(glob.glob(os.path.join(self.rtl, "board", "*.v"))) +
                sorted(glob.glob(os.path.join(self.rtl, "can", "*.v"))))

    def lint(self, board):
        vlt = os.path.join(self.rtl, LINT_VLT)
        core = self.core_files()
        cmds = [["verilator", "--lint-only", "-Wno-fatal", "-Wno-lint", "-Wno-style", "--top-module", "scan_core",
                 vlt] + core,
                ["iverilog", "-g2005", "-s", "scan_core", "-o", os.devnull] + core]
        if board:
            cmds = [["verilator", "--lint-only", "-Wno-fatal", "-Wno-lint", "-Wno-style", "--top-module",
                     "xem3010_top", vlt] + core + self.board_files(),
                    ["iverilog", "-g2005", "-s", "xem3010_top", "-o", os.devnull] + core + self.board_files()]
        for c in cmds:
            rc, out, _ = run_proc(c, self.dir, self.env(), 120)
            if rc != 0:
                return f"{c[0]}: " + " | ".join(out.strip().splitlines()[:3])
        return None

    def icarus_tbs(self, board):
        tbs = [("sim-board", "tb_xem3010", self.core_files() + self.board_files() +
                sorted(glob.glob(os.path.join(ROOT, "testbenches", "verilog", "board", "*.v"))))]
        if not board:
            tbs.insert(0, ("sim-core", "tb_smoke", self.core_files() +
                           [os.path.join(ROOT, "testbenches", "verilog", "tb_smoke.v")]))
        times = {}
        for name, top, srcs in tbs:
            vvp = os.path.join(self.dir, top + ".vvp")
            # -I: the board testbenches' shared packet tasks (testbenches/verilog/common/host_packets.vh).
            inc = os.path.join(ROOT, "testbenches", "verilog", "common")
            rc, out, t1 = run_proc(["iverilog", "-g2005", "-I", inc, "-s", top, "-o", vvp] + srcs, self.dir,
                                   self.env(), 120)
            if rc != 0:
                return dict(status="STILLBORN", reason=f"iverilog {top}: " + out.strip()[:300]), times
            rc, out, t2 = run_proc(["vvp", "-n", vvp], self.dir, self.env(), self.timeouts.get(name, 300))
            times[name] = round(t1 + t2, 2)
            if rc is None:
                return dict(status="TIMEOUT", killer=name, stage="icarus-tb"), times
            if rc != 0 or f"{top}: PASS" not in out:
                fail = [ln for ln in out.splitlines() if "FAIL" in ln][:1]
                return dict(status="KILLED", killer=name, stage="icarus-tb", detail=(fail[0] if fail else
                                                                                      out.strip()[-300:])), times
        return None, times

    def build(self, args):
        """Returns ({binary name: (exe, cwd)}, error text or None, seconds)."""
        cmd = ["cargo", "test", "--release", "--no-run", "--message-format=json-render-diagnostics"] + args
        t0 = time.time()
        p = subprocess.run(["nice", "-n", "10"] + cmd, cwd=ROOT, env=self.env(), capture_output=True, text=True)
        bins = {}
        for line in p.stdout.splitlines():
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if msg.get("reason") == "compiler-artifact" and msg.get("executable") and msg["profile"]["test"]:
                cwd = os.path.dirname(msg["manifest_path"])
                bins[msg["target"]["name"]] = (msg["executable"], cwd)
        err = None
        if p.returncode != 0:
            err = p.stderr.strip()
        return bins, err, time.time() - t0

    def run_one(self, m, stages=None, first=None):
        """Test one mutant (m None: the unmutated RTL, for the baseline). first: a binary to run before the others
        of its stage (the CI list's expected killer)."""
        board = m is not None and m["file"].startswith("rtl/board/")
        res = dict(id=m["id"] if m else "baseline", times={}, build_s=0.0)
        t0 = time.time()
        self.prepare(m)
        why = self.lint(board)
        res["lint_s"] = round(time.time() - t0, 2)
        if why:
            res.update(status="STILLBORN", reason=why)
            return res
        if board or self.icarus_tb == "first" or m is None:
            r, times = self.icarus_tbs(board)
            res["times"].update(times)
            if r:
                res.update(r)
                return res
        if board:   # the Rust suite does not drive the board top
            res.update(status="SURVIVED")
            return res
        r = self.rust_stages(m, res, stages, first)
        if r is None and self.icarus_tb == "last":
            r, times = self.icarus_tbs(board)
            res["times"].update(times)
        res.update(r or dict(status="SURVIVED"))
        return res

    def rust_stages(self, m, res, stages, first):
        for stage, args, order in (stages or STAGES):
            args = [x for i, x in enumerate(args)   # a --test whose file is not (yet) there is left out
                    if not (x == "--test" or (i > 0 and args[i - 1] == "--test")) or
                    os.path.exists(os.path.join(ROOT, "testbenches", "tests",
                                                (args[i + 1] if x == "--test" else x) + ".rs"))]
            bins, err, bt = self.build(args)
            res["build_s"] = round(res["build_s"] + bt, 2)
            if err:
                if m is None:
                    raise RuntimeError(f"the unmutated RTL does not build:\n{err[-3000:]}")
                if "custom build command for `rtl-sim" not in err:
                    # Not the Verilator model: the Rust tests themselves do not build (e.g. a test file being
                    # edited). That is no verdict on the mutant: stop instead of calling it stillborn.
                    raise RuntimeError(f"the Rust tests do not build (not the mutant's fault):\n{err[-3000:]}")
                return dict(status="STILLBORN", reason="build failed: " + err[-400:], stage=stage)
            names = [n for n in order if n in bins] + sorted(n for n in bins if n not in order)
            if first in names:
                names.remove(first)
                names.insert(0, first)
            for name in names:
                exe, cwd = bins[name]
                rc, out, t = run_proc([exe], cwd, self.env(), self.timeouts.get(name, 600))
                res["times"][name] = round(t, 2)
                if m is None and rc != 0:
                    raise RuntimeError(f"the unmutated RTL fails {name}:\n{out[-3000:]}")
                if rc is None:
                    return dict(status="TIMEOUT", killer=name, stage=stage)
                if rc != 0:
                    ft = failed_tests(out)
                    killer = f"{name}::{ft[0]}" if ft else f"{name} (exit {rc})"
                    first_div = [ln.strip() for ln in out.splitlines() if "first divergence" in ln][:1]
                    # The killing binary's output (first-mismatch report, replay command), bounded to 200 kB.
                    log_path = os.path.join(REPORT_DIR, "logs", f"{os.path.basename(m['file'])}-{m['hash']}.txt")
                    os.makedirs(os.path.dirname(log_path), exist_ok=True)
                    with open(log_path, "w") as f:
                        f.write(f"{m['id']}: {m['orig']!r} -> {m['repl']!r}\n{exe}\n\n{out[-200_000:]}")
                    return dict(status="KILLED", killer=killer, stage=stage, failed=len(ft),
                                detail=first_div[0] if first_div else "", log=os.path.relpath(log_path, ROOT))
        return None


# ------------------------------------------------------------------------------------------------ reports
def load_equivalents():
    if not os.path.exists(EQUIV_FILE):
        return {}
    with open(EQUIV_FILE, "rb") as f:
        data = tomllib.load(f)
    out = {}
    for e in data.get("equivalent", []):
        for field in ("id", "reason"):
            if not e.get(field):
                sys.exit(f"mutants: error: {EQUIV_FILE}: every [[equivalent]] needs `{field}` ({e})")
        out[key_of(e["id"])] = e
    return out


def summarize(results, mutants_meta, equiv):
    counts = {s: 0 for s in ("KILLED", "TIMEOUT", "SURVIVED", "STILLBORN")}
    by = {}
    survivors = []
    equivalent = 0
    for r in results:
        counts[r["status"]] += 1
        m = mutants_meta.get(r["id"], {})
        k = (m.get("file", "?"), m.get("op", "?"))
        by.setdefault(k, {s: 0 for s in counts})[r["status"]] += 1
        if r["status"] == "SURVIVED":
            e = equiv.get(key_of(r["id"]))
            if e:
                equivalent += 1
            survivors.append(dict(id=r["id"], equivalent=bool(e), reason=e["reason"] if e else "UNRESOLVED",
                                  orig=m.get("orig"), repl=m.get("repl")))
    # Cost: seconds per mutant (lint + Icarus + builds + tests), by outcome (the stage that killed it).
    cost = {}
    for r in results:
        k = r["status"] + (f"@{r['stage']}" if r.get("stage") and r["status"] == "KILLED" else "")
        cost.setdefault(k, []).append((r.get("total_s", 0.0), r.get("build_s", 0.0)))
    cost = {k: dict(n=len(v), median_s=round(statistics.median(t for t, _ in v), 1),
                    mean_s=round(statistics.fmean(t for t, _ in v), 1),
                    median_build_s=round(statistics.median(b for _, b in v), 1)) for k, v in sorted(cost.items())}
    # Kill rate per scope: the core (rtl/*.v, the Rust suite and the Icarus testbenches) and the board top
    # (rtl/board/*.v, the board testbench only).
    scopes = {}
    for r in results:
        f = mutants_meta.get(r["id"], {}).get("file", r["id"].split(":")[0])
        sc = scopes.setdefault("board" if f.startswith("rtl/board/") else "core",
                               dict(total=0, detected=0, equivalent=0, stillborn=0))
        sc["total"] += 1
        sc["detected"] += r["status"] in ("KILLED", "TIMEOUT")
        sc["stillborn"] += r["status"] == "STILLBORN"
        sc["equivalent"] += r["status"] == "SURVIVED" and key_of(r["id"]) in equiv
    for sc in scopes.values():
        live_sc = sc["total"] - sc["stillborn"] - sc["equivalent"]
        sc["kill_rate"] = round(sc["detected"] / live_sc, 4) if live_sc else None
    live = counts["KILLED"] + counts["TIMEOUT"] + counts["SURVIVED"] - equivalent
    detected = counts["KILLED"] + counts["TIMEOUT"]
    return dict(total=len(results), **{s.lower(): v for s, v in counts.items()}, equivalent=equivalent,
                non_equivalent=live, kill_rate=round(detected / live, 4) if live else None,
                kill_rate_without_timeouts=round(counts["KILLED"] / live, 4) if live else None,
                unresolved=[s["id"] for s in survivors if not s["equivalent"]], survivors=survivors, cost=cost,
                scopes=scopes,
                by_file_op=[dict(file=f, op=o, **c) for (f, o), c in sorted(by.items())])


def print_summary(s, title):
    log(f"\n==== {title} ====")
    log(f"mutants {s['total']}: killed {s['killed']}, timeout {s['timeout']} (hang detected), survived "
        f"{s['survived']} ({s['equivalent']} equivalent), stillborn {s['stillborn']}")
    if s["kill_rate"] is not None:
        log(f"kill rate over non-equivalent mutants: {100 * s['kill_rate']:.1f} % "
            f"({s['killed'] + s['timeout']}/{s['non_equivalent']}; without timeouts "
            f"{100 * s['kill_rate_without_timeouts']:.1f} %)")
    for k, sc in sorted(s.get("scopes", {}).items()):
        if sc["kill_rate"] is not None:
            log(f"  {k}: {sc['total']} mutants, kill rate {100 * sc['kill_rate']:.1f} % over non-equivalent "
                f"({sc['detected']} detected, {sc['equivalent']} equivalent, {sc['stillborn']} stillborn)")
    for k, c in s.get("cost", {}).items():
        log(f"  cost {k}: {c['n']} mutants, median {c['median_s']} s (mean {c['mean_s']} s, median build "
            f"{c['median_build_s']} s)")
    for sv in s["survivors"]:
        tag = "equivalent" if sv["equivalent"] else "UNRESOLVED"
        reason = " ".join(sv["reason"].split())
        log(f"  SURVIVED {sv['id']} [{tag}] {sv['orig']!r} -> {sv['repl']!r}: {reason[:300]}")


def write_json(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------------------ commands
def cmd_list(a):
    ms = all_mutants(a.files, a.ops, a.core_only)
    ms = select(ms, None, a.sample, a.seed, parse_shard(a.shard) if a.shard else None)
    per = {}
    for m in ms:
        per.setdefault(m["file"], {}).setdefault(m["op"], 0)
        per[m["file"]][m["op"]] += 1
    if a.json:
        print(json.dumps(dict(mutants=[{k: m[k] for k in ("id", "file", "line", "col", "op", "orig", "repl")}
                                       for m in ms], per_file_op=per), indent=1))
        return 0
    if not a.counts:
        for m in ms:
            print(f"{m['id']}  {m['orig']!r} -> {m['repl']!r}")
    ops = sorted({o for d in per.values() for o in d})
    print("\n%-28s" % "file" + "".join("%8s" % o for o in ops) + "%8s" % "total")
    for f, d in per.items():
        print("%-28s" % f + "".join("%8d" % d.get(o, 0) for o in ops) + "%8d" % sum(d.values()))
    print("%-28s" % "total" + "".join("%8d" % sum(d.get(o, 0) for d in per.values()) for o in ops) + "%8d" % len(ms))
    return 0


def cmd_show(a):
    ms = {key_of(m["id"]): m for m in all_mutants()}
    for i in a.ids:
        m = ms.get(key_of(i))
        if not m:
            print(f"{i}: not generated from the current rtl/")
            continue
        src = open(os.path.join(ROOT, m["file"])).read()
        new = genmut.apply(src, m)
        ln = m["line"] - 1
        print(f"{m['id']}\n  - {src.splitlines()[ln].strip()}\n  + {new.splitlines()[ln].strip()}")
    return 0


def baseline_timeouts(worker, a):
    """Run the unmutated RTL through the same builds once (cached per rtl hash + tool settings): the suite must
    pass, and each binary's time sets its timeout (factor x time + slack)."""
    key = f"{rtl_hash()}-O{a.opt}-inc{int(not a.no_incremental)}"
    path = os.path.join(REPORT_DIR, "baseline.json")
    if os.path.exists(path):
        b = json.load(open(path))
        if b.get("key") == key:
            return b
    log("baseline: the unmutated RTL through every stage (sets the per-binary timeouts)")
    r = worker.run_one(None)
    if r["status"] != "SURVIVED":
        sys.exit(f"mutants: error: the unmutated RTL is {r['status']}: {r}")
    b = dict(key=key, times=r["times"], build_s=r["build_s"])
    write_json(path, b)
    return b


def cmd_run(a, ci_mode=False):
    ms = all_mutants(a.files, a.ops, a.core_only)
    ms = select(ms, a.only, a.sample, a.seed, parse_shard(a.shard) if a.shard else None)
    if not ms:
        sys.exit("mutants: error: no mutants selected")
    meta = {m["id"]: m for m in ms}
    check_stage_packages()
    report_path = a.report or os.path.join(
        REPORT_DIR, "ci.json" if ci_mode else
        f"report-{a.shard.replace('/', 'of') if a.shard else 'all'}.json")
    done = {}
    if a.resume and os.path.exists(report_path):
        old = json.load(open(report_path))
        if old.get("rtl_hash") == rtl_hash():
            done = {r["id"]: r for r in old["results"] if r["id"] in meta}
            log(f"resume: {len(done)} mutants already in {os.path.relpath(report_path, ROOT)}")
    workers = [Worker(0, a.opt, not a.no_incremental, {}, "ci" if ci_mode else None, a.icarus_tb, a.workers)]
    if not ci_mode:
        b = baseline_timeouts(workers[0], a)
    workers += [Worker(j, a.opt, not a.no_incremental, {}, None, a.icarus_tb, a.workers) for j in range(1, a.jobs)]
    if not ci_mode:
        to = {n: max(120.0, a.timeout_factor * t + 60) for n, t in b["times"].items()}
        for w in workers:
            w.timeouts = to
    todo = [m for m in ms if m["id"] not in done]
    log(f"mutants: {len(ms)} selected ({len(todo)} to run) on {a.jobs} worker(s); report "
        f"{os.path.relpath(report_path, ROOT)}")
    results = dict(done)
    lock = threading.Lock()
    header = dict(tool_version=TOOL_VERSION, rtl_hash=rtl_hash(), shard=a.shard, sample=a.sample, seed=a.seed,
                  opt=a.opt, icarus_tb=a.icarus_tb, command=" ".join(sys.argv[1:]), selected=len(ms))
    queue = list(todo)
    t_start = time.time()

    def save():
        rs = [dict(results[m["id"]], **{k: m[k] for k in ("file", "line", "op", "orig", "repl")})
              for m in ms if m["id"] in results]
        write_json(report_path, dict(header, results=rs, summary=summarize(rs, meta, load_equivalents())))

    def work(w):
        while True:
            with lock:
                if not queue:
                    return
                m = queue.pop(0)
            t0 = time.time()
            try:
                r = w.run_one(m)
            except Exception as e:   # a tool error is not a verdict: say so and stop this worker
                log(f"[{w.name}] ERROR on {m['id']}: {e}")
                raise
            r["total_s"] = round(time.time() - t0, 2)
            with lock:
                results[m["id"]] = r
                save()
                n = len(results)
            what = r.get("killer") or r.get("reason", "")
            log(f"[{w.name}] {n}/{len(ms)} {r['status']:9s} {m['id']} ({r['total_s']:.0f} s) {what[:110]}")

    threads = [threading.Thread(target=work, args=(w,)) for w in workers]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    save()
    rep = json.load(open(report_path))
    log(f"wall time {time.time() - t_start:.0f} s")
    print_summary(rep["summary"], os.path.relpath(report_path, ROOT))
    return rep


def cmd_merge(a):
    reps = [json.load(open(p)) for p in a.reports]
    hashes = {r["rtl_hash"] for r in reps}
    if len(hashes) != 1:
        sys.exit(f"mutants: error: the reports are of different RTL trees ({', '.join(sorted(hashes))})")
    by_id = {}
    for p, r in zip(a.reports, reps):
        for x in r["results"]:
            if x["id"] in by_id and by_id[x["id"]]["status"] != x["status"]:
                # A later report (a re-run, e.g. after a new test) overrides an earlier one: say so.
                log(f"note: {x['id']} is {by_id[x['id']]['status']} in an earlier report and {x['status']} in {p}; "
                    f"taking {x['status']}")
            by_id[x["id"]] = x
    results = sorted(by_id.values(), key=lambda x: (x["file"], x["line"], x["id"]))
    meta = {x["id"]: x for x in results}
    s = summarize(results, meta, load_equivalents())
    out = a.out or os.path.join(REPORT_DIR, "summary.json")
    write_json(out, dict(tool_version=TOOL_VERSION, rtl_hash=hashes.pop(), reports=a.reports, results=results,
                         summary=s))
    print_summary(s, f"merged {len(reps)} report(s) -> {os.path.relpath(out, ROOT)}")
    killers = {}
    for x in results:
        if x.get("killer"):
            b = x["killer"].split("::")[0]
            killers[b] = killers.get(b, 0) + 1
    log("killing binary: " + ", ".join(f"{k} {v}" for k, v in sorted(killers.items(), key=lambda kv: -kv[1])))
    return 1 if s["unresolved"] else 0


def cmd_ci(a):
    a.only = CI_MUTANTS
    rep = cmd_run(a, ci_mode=True)
    bad = [r for r in rep["results"] if r["status"] not in ("KILLED", "TIMEOUT")]
    if bad:
        for r in bad:
            log(f"mutants ci: FAIL {r['id']} is {r['status']} {r.get('reason', '')}")
        return 1
    log(f"mutants ci: all {len(rep['results'])} listed mutants killed")
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)

    def sel(p):
        p.add_argument("--files", nargs="*", help="only RTL files whose path contains one of these (e.g. cog_unit.v, board/)")
        p.add_argument("--ops", nargs="*", help="only these operators (see tools/mutants/genmut.py)")
        p.add_argument("--core-only", action="store_true", help="leave out rtl/board/*.v")

    p = sub.add_parser("list", help="list the mutants and the counts per file and operator")
    sel(p)
    p.add_argument("--counts", action="store_true", help="only the table of counts")
    p.add_argument("--sample", type=int, help="as for run: what `run` with the same options would test")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--shard")
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("show", help="the mutated line of each id")
    p.add_argument("ids", nargs="+")

    def runopts(p):
        p.add_argument("--jobs", type=int, default=1, help="parallel workers (each its own target dir)")
        p.add_argument("--opt", type=int, default=1, choices=(0, 1, 2, 3),
                       help="C++ -O level of the generated model in mutant builds (default 1)")
        p.add_argument("--no-incremental", action="store_true", help="no incremental Rust builds")
        p.add_argument("--timeout-factor", type=float, default=10.0,
                       help="timeout of a test binary: factor x its baseline time + 60 s (at least 120 s); a "
                            "shared machine slows binaries down 5x and more")
        p.add_argument("--icarus-tb", choices=("first", "last", "off"), default="first",
                       help="when the Icarus testbenches (sim-core, sim-board) run for core mutants: first (the "
                            "fastest killers, default), last, or off (measures the Rust suite alone)")
        p.add_argument("--workers", default="w", metavar="PREFIX",
                       help="name prefix of the worker directories (target/mutants/<PREFIX><j>): two runs at once "
                            "on one machine need different prefixes")
        p.add_argument("--report", help="report path (default build/mutants/report-<shard>.json)")
        p.add_argument("--resume", action="store_true", help="keep the results already in the report")

    p = sub.add_parser("run", help="run the campaign (or a sample or shard of it)")
    sel(p)
    runopts(p)
    p.add_argument("--only", nargs="*", help="only these mutant ids")
    p.add_argument("--sample", type=int, help="a deterministic sample of K mutants (with --seed)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--shard", help="k/n: the k-th of n deterministic shards (1-based)")
    p = sub.add_parser("merge", help="combine shard reports into one summary (a later report overrides an earlier "
                                     "one on the same mutant)")
    p.add_argument("reports", nargs="+")
    p.add_argument("--out")
    p = sub.add_parser("ci", help="the fixed CI subset")
    runopts(p)
    a = ap.parse_args()
    if a.cmd == "list":
        return cmd_list(a)
    if a.cmd == "show":
        return cmd_show(a)
    if a.cmd == "merge":
        return cmd_merge(a)
    if a.jobs < 1:
        sys.exit("mutants: error: --jobs must be >= 1")
    if a.cmd == "ci":
        a.files = a.ops = None
        a.core_only = False
        a.sample = a.shard = None
        a.seed = 0
        a.no_incremental = True   # the CI target directory is a copy of target/release: same profile, no rebuild
        return cmd_ci(a)
    rep = cmd_run(a)
    return 1 if rep["summary"]["unresolved"] else 0


if __name__ == "__main__":
    sys.exit(main())
