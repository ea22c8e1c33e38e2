#!/usr/bin/env bash
# Verilator / compiler option lab: builds the plain C++ main loop over scan_core with several option sets and
# replays the exact `scangen bench` input trace through each, so that options can be compared before adopting
# one in crates/rtl-sim/build.rs. Every build is one translation unit (model + loop), as rtl-sim builds it.
#
#   target/release/scangen bench --dump-trace /tmp/trace.bin      # the bench's trace (seed 1, 2^20 cycles)
#   tools/vl_speedlab.sh /tmp/trace.bin [CYCLES] [REPS] [CONFIGS]  # CYCLES default 10^7, REPS default 3
#
# CONFIGS (comma-separated, default all): base (untraced, -O3, x fast: rtl-sim's default flags, and the edge of
# the binding: one eval per edge, vl_bind::edge), two_eval (base, the clock low then high, two evals per edge),
# trace (base with --trace compiled in, unused), O2, native (-march=native), pgo (-fprofile-generate on the
# first 2^20 cycles, then -fprofile-use), pgo_native, inline (Verilator --inline-mult 10000 --output-split 0),
# nofp (-fno-plt -fomit-frame-pointer -fno-stack-protector), ref (base built from the RTL in $SPEEDLAB_REF_RTL,
# e.g. a `git worktree` of an older commit's rtl/: an RTL change's effect on simulation speed). Prints one line
# per config: best cycles/s of REPS runs, the ratio to `base` measured in the same run, and the output checksum
# (must be equal for all). SPEEDLAB_IR=1: instead of timing, Valgrind's instruction count per cycle (cachegrind,
# the runs of CYCLES and 2 CYCLES edges subtracted; deterministic, so it compares RTL and option changes on a
# noisy machine; REPS ignored). SPEEDLAB_RTL: the RTL directory of every config but ref (default rtl/).
# Work files go to ${SPEEDLAB_DIR:-/tmp/vl_speedlab}. Run it under `nice` on a shared machine.
set -euo pipefail

trace=${1:?usage: tools/vl_speedlab.sh TRACE.bin [CYCLES] [REPS] [CONFIGS]}
cycles=${2:-10000000}
reps=${3:-3}
configs=${4:-base,two_eval,trace,O2,native,pgo,pgo_native,inline,nofp}
rtl_dir=${SPEEDLAB_RTL:-$(cd "$(dirname "$0")/.." && pwd)/rtl}
ref_rtl=${SPEEDLAB_REF_RTL:-}
ir=${SPEEDLAB_IR:-0}
root=$(cd "$(dirname "$0")/.." && pwd)
work=${SPEEDLAB_DIR:-/tmp/vl_speedlab}
[ -f "$trace" ] || { echo "vl_speedlab: trace file $trace not found (scangen bench --dump-trace FILE)" >&2; exit 2; }
vroot=$(verilator --getenv VERILATOR_ROOT)
inc="$vroot/include"
mkdir -p "$work"

# The loop: scan_iface::Inputs / Outputs as C structs (repr(C), the trace file's records), the per-cycle
# apply/collect of the binding (as rtl-sim's former hand-written shim had them), the edge (ONE_EVAL_PREV: the
# clock's previous-value member set low and the clock high, one eval; otherwise two evals), and the checksum of
# the bench's plain loop.
cat >"$work/main.cpp" <<'EOF'
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <vector>
#include "verilated.h"
#include VMODEL_H
#include "Vscan_core___024root.h"
struct ScInputs {
    uint32_t task_x, task_y, task_dx, task_dy, reg_wdata;
    uint16_t task_n, task_settle, task_thresh, adc;
    uint8_t rst, task_valid, task_avg, task_id, task_mode, task_cont, reg_we, reg_addr, res_ready, pix_ready;
    uint8_t pad[2];
};
struct ScOutputs {
    uint64_t res_sw;
    uint32_t res_sv;
    uint16_t dac_x, dac_y, res_pmin, res_pmax, res_count, res_nabove, pix_value, pix_index;
    uint16_t cnt_sat, cnt_pixdrop, cnt_badtask, cnt_cfgerr, cnt_xfsat;
    uint8_t task_ready, res_valid, res_id, res_flags, pix_valid, pix_id, pix_last, busy, err, delay;
};
template <typename M>
inline void sc_apply(M* t, const ScInputs* in) {
    t->rst_i = in->rst & 1u;
    t->task_valid_i = in->task_valid & 1u;
    t->task_x_i = in->task_x & 0xFFFFFFFu;
    t->task_y_i = in->task_y & 0xFFFFFFFu;
    t->task_dx_i = in->task_dx & 0xFFFFFFFu;
    t->task_dy_i = in->task_dy & 0xFFFFFFFu;
    t->task_n_i = in->task_n & 0x7FFFu;
    t->task_avg_i = in->task_avg & 0xFu;
    t->task_settle_i = in->task_settle;
    t->task_thresh_i = in->task_thresh & 0x3FFFu;
    t->task_id_i = in->task_id;
    t->task_mode_i = in->task_mode & 3u;
    t->task_cont_i = in->task_cont & 1u;
    t->reg_we_i = in->reg_we & 1u;
    t->reg_addr_i = in->reg_addr & 0xFu;
    t->reg_wdata_i = in->reg_wdata;
    t->adc_i = in->adc & 0x3FFFu;
    t->res_ready_i = in->res_ready & 1u;
    t->pix_ready_i = in->pix_ready & 1u;
}

template <typename M>
inline void sc_collect(const M* t, ScOutputs* o) {
    o->task_ready = t->task_ready_o;
    o->dac_x = t->dac_x_o;
    o->dac_y = t->dac_y_o;
    o->res_valid = t->res_valid_o;
    o->res_id = t->res_id_o;
    o->res_sw = t->res_sw_o;
    o->res_sv = t->res_sv_o;
    o->res_pmin = t->res_pmin_o;
    o->res_pmax = t->res_pmax_o;
    o->res_count = t->res_count_o;
    o->res_nabove = t->res_nabove_o;
    o->res_flags = t->res_flags_o;
    o->pix_valid = t->pix_valid_o;
    o->pix_value = t->pix_value_o;
    o->pix_index = t->pix_index_o;
    o->pix_id = t->pix_id_o;
    o->pix_last = t->pix_last_o;
    o->busy = t->busy_o;
    o->err = t->err_o;
    o->cnt_sat = t->cnt_sat_o;
    o->cnt_pixdrop = t->cnt_pixdrop_o;
    o->cnt_badtask = t->cnt_badtask_o;
    o->cnt_cfgerr = t->cnt_cfgerr_o;
    o->cnt_xfsat = t->cnt_xfsat_o;
    o->delay = t->delay_o;
}
static_assert(sizeof(ScInputs) == 40, "scan_iface::Inputs is 40 bytes");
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
        t.clk_i = 0;
        t.eval();   // initial blocks and the settle region, with the clock low (as vl-bind's new())
        auto t0 = std::chrono::steady_clock::now();
        for (uint64_t i = 0; i < n; ++i) {
            sc_apply(&t, &tr[k]);
#ifdef ONE_EVAL_PREV
            t.rootp->ONE_EVAL_PREV = 0;
#else
            t.clk_i = 0;
            t.eval();
#endif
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

verilate() { # dir, rtl dir, extra verilator args...
    local d=$1 r=$2; shift 2
    if [ ! -f "$d/Vscan_core__ALL.cpp" ]; then
        verilator --cc -O3 --x-assign fast --x-initial fast --no-timing -Wno-fatal -Wno-lint -Wno-style \
            --top-module scan_core --prefix Vscan_core "$@" -Mdir "$d" -I"$r" "$r"/*.v >/dev/null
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
    # The clock's previous-value member (Verilator 5.006: __Vtrigrprev__TOP__clk_i; 5.04x: __Vtrigprevexpr_...).
    local prev
    prev=$(grep -o '__Vtrig[a-z]*prev[a-z]*_*TOP__clk_i[_0-9]*' "$d/Vscan_core___024root.h" | head -1)
    [ -n "$prev" ] || { echo "vl_speedlab: no clock trigger member in $d/Vscan_core___024root.h" >&2; exit 2; }
    [ "$two" = 1 ] || set -- "$@" -DONE_EVAL_PREV="$prev"
    g++ -std=c++17 -O3 -fno-semantic-interposition "$@" -I"$inc" -I"$inc/vltstd" -I"$d" \
        -I"$work" -DVMODEL_H='"Vscan_core.h"' -DMODEL_ALL='"Vscan_core__ALL.cpp"' \
        -DVL_THREADED=1 "$work/unity.cpp" "$d/rt.o" "$d/rt_thr.o" "$d/rt_vcd.o" -o "$out" -lpthread
}

declare -A rate sum
order=()
for c in ${configs//,/ }; do
    d="$work/m_$c"
    flags=()
    vargs=()
    two=0
    r=$rtl_dir
    case $c in
        base) ;;
        two_eval) two=1 ;;
        ref) [ -n "$ref_rtl" ] && [ -d "$ref_rtl" ] || { echo "vl_speedlab: config ref needs SPEEDLAB_REF_RTL=<rtl directory>" >&2; exit 2; }
             r=$ref_rtl ;;
        trace) vargs=(--trace) flags=(-DVM_TRACE=1) ;;
        O2) flags=(-O2) ;;
        native | pgo_native) flags=(-march=native) ;;
        pgo) ;;
        inline) vargs=(--inline-mult 10000 --output-split 0) ;;
        nofp) flags=(-fno-plt -fomit-frame-pointer -fno-stack-protector) ;;
        *) echo "vl_speedlab: unknown config $c (allowed base,two_eval,trace,O2,native,pgo,pgo_native,inline,nofp,ref)" >&2; exit 2 ;;
    esac
    mkdir -p "$d"
    verilate "$d" "$r" "${vargs[@]}"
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
if [ "$ir" = 1 ]; then
    command -v valgrind >/dev/null 2>&1 || { echo "vl_speedlab: SPEEDLAB_IR=1 needs valgrind (apt-get install valgrind)" >&2; exit 2; }
    irefs() { # binary cycles -> instructions executed (whole process)
        valgrind --tool=cachegrind --cache-sim=no --cachegrind-out-file=/dev/null "$1" "$trace" "$2" 1 2>&1 >/dev/null |
            awk '/I *refs:/ { gsub(",", "", $4); print $4 }'
    }
    printf '%-12s %14s %8s\n' config instr/cycle ratio
    base_ir=
    for c in "${order[@]}"; do
        a=$(irefs "$work/m_$c/sim" "$cycles")
        b=$(irefs "$work/m_$c/sim" $((2 * cycles)))
        x=$(awk -v a="$a" -v b="$b" -v n="$cycles" 'BEGIN{printf "%.1f", (b - a) / n}')
        [ -n "$base_ir" ] || base_ir=$x
        printf '%-12s %14s %8.3f\n' "$c" "$x" "$(awk -v a="$x" -v b="$base_ir" 'BEGIN{print a/b}')"
    done
    echo "(instructions per edge: runs of $cycles and $((2 * cycles)) edges of trace $trace, cachegrind; ratio to ${order[0]})"
    exit 0
fi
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
