#!/usr/bin/env python3
"""C++ compiler wrapper for mutant builds (tools/mutants.py sets CXX to this file; the `cc` crate honours CXX).

* The Verilator runtime (verilated.cpp, verilated_vcd_c.cpp, verilated_threads.cpp) is the same for every mutant
  and costs ~35 s of the ~45 s C++ time at -O3: its objects are cached under $MUTANTS_CXX_CACHE, keyed by the
  compiler, the flags (without -o and the per-build include directories), the source and the Verilator include
  directory listing (name, size, mtime).
* $MUTANTS_CXX_OPT (e.g. 1) appends -O<n> to the compile of the generated model (the last -O wins), so mutants can
  be built at -O1 without touching crates/rtl-sim/build.rs.
Everything else is passed through to $MUTANTS_REAL_CXX (default c++) unchanged.
"""
import hashlib
import os
import shutil
import subprocess
import sys

RUNTIME = ("verilated.cpp", "verilated_vcd_c.cpp", "verilated_threads.cpp")


def main():
    real = os.environ.get("MUTANTS_REAL_CXX", "c++")
    args = sys.argv[1:]
    srcs = [a for a in args if a.endswith(".cpp") and not a.startswith("-")]
    out = None
    if "-o" in args:
        out = args[args.index("-o") + 1]
    cache = os.environ.get("MUTANTS_CXX_CACHE")
    if "-c" in args and out and len(srcs) == 1 and os.path.basename(srcs[0]) in RUNTIME and cache:
        src = srcs[0]
        h = hashlib.sha256()
        h.update(subprocess.run([real, "--version"], capture_output=True).stdout)
        skip = False
        for a in args:
            if skip:
                skip = False
                continue
            if a == "-o":
                skip = True
                continue
            if a.startswith("-I") and "/out/" in a:   # per-build directories (the generated model)
                continue
            h.update(a.encode() + b"\0")
        h.update(open(src, "rb").read())
        inc = os.path.dirname(src)
        for name in sorted(os.listdir(inc)):
            st = os.stat(os.path.join(inc, name))
            h.update(f"{name}:{st.st_size}:{int(st.st_mtime)}".encode())
        obj = os.path.join(cache, h.hexdigest()[:24] + ".o")
        if os.path.exists(obj):
            shutil.copyfile(obj, out)
            return 0
        rc = subprocess.call([real] + args)
        if rc == 0:
            os.makedirs(cache, exist_ok=True)
            tmp = obj + f".{os.getpid()}.tmp"
            shutil.copyfile(out, tmp)
            os.replace(tmp, obj)
        return rc
    opt = os.environ.get("MUTANTS_CXX_OPT")
    if opt and "-c" in args and any(os.path.basename(s) == "scan_core_unity.cpp" for s in srcs):
        args = args + [f"-O{opt}"]
    return subprocess.call([real] + args)


if __name__ == "__main__":
    sys.exit(main())
