#!/usr/bin/env bash
# Verilator / compiler option lab: builds the plain C++ main loop over scan_core with several option sets and
# replays the exact `scangen bench` input trace through each, so that options can be compared before adopting
# one in crates/rtl-sim/build.rs. Every build is one translation unit (model + loop), as rtl-sim builds it.
#
#   target/release/scangen bench --dump-trace /tmp/trace.bin      # the bench's trace (seed 1, 2^20 cycles)
#   tools/vl_speedlab.sh /tmp/trace.bin [CYCLES] [REPS] [CONFIGS]  # CYCLES default 10^7, REPS default 3
#
# CONFIGS (comma-separated, default all): base (untraced, -O3, x fast: rtl-sim's default flags), trace (base
# with --trace compiled in, unused), O2, native (-march=native), pgo (-fprofile-generate on the first 2^20
# cycles, then -fprofile-use), pgo_native, inline (Verilator --inline-mult 10000 --output-split 0),
# nofp (-fno-plt -fomit-frame-pointer -fno-stack-protector). Prints one line per config: best cycles/s of REPS
# runs, the ratio to `base` measured in the same run, and the output checksum (must be equal for all).
# Work files go to ${SPEEDLAB_DIR:-/tmp/vl_speedlab}. Run it under `nice` on a shared machine.
set -euo pipefail

trace=${1:?usage: tools/vl_speedlab.sh TRACE.bin [CYCLES] [REPS] [CONFIGS]}
cycles=${2:-10000000}
reps=${3:-3}
configs=${4:-base,trace,O2,native,pgo,pgo_native,inline,nofp}
root=$(cd "$(dirname "$0")/.." && pwd)
work=${SPEEDLAB_DIR:-/tmp/vl_speedlab}
[ -f "$trace" ] || { echo "vl_speedlab: trace file $trace not found (scangen bench --dump-trace FILE)" >&2; exit 2; }
vroot=$(verilator --getenv VERILATOR_ROOT)
inc="$vroot/include"
mkdir -p "$work"

# The loop: the per-cycle apply/collect of rtl-sim's shim (csrc/shim_model.inc), two evals per edge, and the
# checksum of sc_plain_loop.
cat >"$work/main.cpp" <<'EOF'
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>
#include "shim.h"
#include "verilated.h"
#include VMODEL_H
EOF
sed -n '/^template <typename M>/,/^}  \/\/ namespace/p' "$root/crates/rtl-sim/csrc/shim_model.inc" \
    | awk '/^struct /{exit} {print}' >>"$work/main.cpp"
cat >>"$work/main.cpp" <<'EOF'
int main(int argc, char** argv) {
    FILE* f = std::fopen(argv[1], "rb");
    if (!f) { std::perror(argv[1]); return 2; }
    std::vector<ScInputs> tr;
    ScInputs in;
    while (std::fread(&in, sizeof in, 1, f) == 1) tr.push_back(in);
    std::fclose(f);
    const uint64_t n = std::strtoull(argv[2], nullptr, 10);
    const int reps = std::atoi(argv[3]);
    double best = 1e30;
    uint64_t sum = 0;
    for (int r = 0; r < reps; ++r) {
        VerilatedContext ctx;
        Vscan_core t(&ctx);
        ScOutputs o;
        size_t k = 0;
        sum = 0;
        auto t0 = std::chrono::steady_clock::now();
        for (uint64_t i = 0; i < n; ++i) {
            sc_apply(&t, &tr[k]);
            t.clk_i = 0;
            t.eval();
            t.clk_i = 1;
            t.eval();
            sc_collect(&t, &o);
            sum = sum * 31u + o.dac_x + (uint64_t(o.dac_y) << 14) + o.res_sw + o.res_valid + o.pix_value + o.busy;
            if (++k == tr.size()) k = 0;
        }
        double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (s < best) best = s;
        t.final();
    }
    std::printf("%.0f %llu\n", n / best, (unsigned long long)sum);
    return 0;
}
EOF
# The unity source: the generated model and the loop in one translation unit.
cat >"$work/unity.cpp" <<'EOF'
#include MODEL_ALL
#include "main.cpp"
EOF

verilate() { # dir, extra verilator args...
    local d=$1; shift
    if [ ! -f "$d/Vscan_core__ALL.cpp" ]; then
        verilator --cc -O3 --x-assign fast --x-initial fast --no-timing -Wno-fatal -Wno-lint -Wno-style \
            --top-module scan_core --prefix Vscan_core "$@" -Mdir "$d" -I"$root/rtl" "$root"/rtl/*.v >/dev/null
        # the one file that includes every generated .cpp
        (cd "$d" && ls Vscan_core*.cpp | grep -v __ALL | sed 's/.*/#include "&"/' >Vscan_core__ALL.cpp)
    fi
}
runtime() { # dir flags...: the Verilator runtime, compiled once per flag set
    local d=$1; shift
    [ -f "$d/rt.o" ] || g++ -std=c++17 -O2 "$@" -I"$inc" -I"$inc/vltstd" -I"$d" -c "$inc/verilated.cpp" -o "$d/rt.o"
    [ -f "$d/rt_thr.o" ] || g++ -std=c++17 -O2 "$@" -I"$inc" -I"$inc/vltstd" -I"$d" -c "$inc/verilated_threads.cpp" -o "$d/rt_thr.o"
    [ -f "$d/rt_vcd.o" ] || g++ -std=c++17 -O2 "$@" -I"$inc" -I"$inc/vltstd" -I"$d" -c "$inc/verilated_vcd_c.cpp" -o "$d/rt_vcd.o"
}
build() { # dir out flags...
    local d=$1 out=$2; shift 2
    g++ -std=c++17 -O3 -fno-semantic-interposition "$@" -I"$inc" -I"$inc/vltstd" -I"$d" \
        -I"$root/crates/rtl-sim/csrc" -I"$work" -DVMODEL_H='"Vscan_core.h"' -DMODEL_ALL='"Vscan_core__ALL.cpp"' \
        -DVL_THREADED=1 "$work/unity.cpp" "$d/rt.o" "$d/rt_thr.o" "$d/rt_vcd.o" -o "$out" -lpthread
}

declare -A rate sum
order=()
for c in ${configs//,/ }; do
    d="$work/m_$c"
    flags=()
    vargs=()
    case $c in
        base) ;;
        trace) vargs=(--trace) flags=(-DVM_TRACE=1) ;;
        O2) flags=(-O2) ;;
        native | pgo_native) flags=(-march=native) ;;
        pgo) ;;
        inline) vargs=(--inline-mult 10000 --output-split 0) ;;
        nofp) flags=(-fno-plt -fomit-frame-pointer -fno-stack-protector) ;;
        *) echo "vl_speedlab: unknown config $c (allowed base,trace,O2,native,pgo,pgo_native,inline,nofp)" >&2; exit 2 ;;
    esac
    mkdir -p "$d"
    verilate "$d" "${vargs[@]}"
    runtime "$d" "${flags[@]}"
    if [[ $c == pgo* ]]; then
        rm -f "$d"/*.gcda
        build "$d" "$d/gen" "${flags[@]}" -fprofile-generate -fprofile-dir="$d/prof"
        "$d/gen" "$trace" 1048576 1 >/dev/null
        build "$d" "$d/sim" "${flags[@]}" -fprofile-use -fprofile-dir="$d/prof" -fprofile-correction -Wno-missing-profile
    else
        # O2 replaces the -O3 given first (the last -O wins)
        build "$d" "$d/sim" "${flags[@]}"
    fi
    order+=("$c")
done
# Measure after all builds, interleaved rep by rep, so that load changes hit every config alike.
for c in "${order[@]}"; do rate[$c]=0; done
for ((r = 0; r < reps; r++)); do
    for c in "${order[@]}"; do
        read -r x s < <("$work/m_$c/sim" "$trace" "$cycles" 1)
        sum[$c]=$s
        if awk -v a="$x" -v b="${rate[$c]}" 'BEGIN{exit !(a > b)}'; then rate[$c]=$x; fi
    done
done
base=${rate[base]:-${rate[${order[0]}]}}
printf '%-12s %14s %8s  %s\n' config cycles/s ratio checksum
for c in "${order[@]}"; do
    printf '%-12s %14.0f %8.3f  %s\n' "$c" "${rate[$c]}" "$(awk -v a="${rate[$c]}" -v b="$base" 'BEGIN{print a/b}')" "${sum[$c]}"
done
echo "($cycles cycles per run, best of $reps, trace $trace)"
