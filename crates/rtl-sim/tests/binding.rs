//! The binding itself: reset state through the FFI, independent instances in parallel threads, and VCD tracing
//! of RTL internals.

use rtl_sim::{RandReset, RtlCore, RtlError, Variant};
use scan_iface::{Inputs, Outputs, ScanCoreModel};

fn reset() -> Inputs {
    Inputs { rst: 1, ..Inputs::default() }
}

/// A deterministic stimulus: one task (x = 100 + 17 k, 4 samples), then idle, repeated.
fn inputs(k: u64) -> Inputs {
    let mut i = Inputs { adc: (k * 37 % 16000) as u16, res_ready: 1, pix_ready: 1, ..Inputs::default() };
    if k % 40 == 1 {
        i.task_valid = 1;
        i.task_x = ((100 + 17 * (k / 40)) as u32 % 16000) << 14;
        i.task_y = 500 << 14;
        i.task_dx = 1 << 14;
        i.task_n = 4;
        i.task_mode = 1;
    }
    i
}

fn run(cycles: u64) -> Vec<Outputs> {
    let mut c = RtlCore::new().unwrap();
    c.step(&reset());
    (0..cycles).map(|k| c.step(&inputs(k))).collect()
}

#[test]
fn reset_state_through_the_ffi() {
    let mut c = RtlCore::new().unwrap();
    let o = c.step(&reset());
    assert_eq!(o, Outputs { task_ready: 1, ..Outputs::default() });
    assert_eq!(c.cycles(), 1);
    assert_eq!(c.outputs(), o);
}

#[test]
fn instances_in_parallel_threads_do_not_interfere() {
    let alone = run(20_000);
    assert!(alone.iter().any(|o| o.res_valid == 1), "the stimulus must produce results");
    // Four instances stepped concurrently, each with its own VerilatedContext, must match the solo run.
    let handles: Vec<_> = (0..4).map(|_| std::thread::spawn(|| run(20_000))).collect();
    for h in handles {
        assert!(h.join().unwrap() == alone, "a concurrently stepped instance diverged");
    }
}

#[test]
fn vcd_traces_rtl_internals() {
    if RtlCore::trace_format() == "FST" {
        return fst_trace_is_written();
    }
    let path = std::env::temp_dir().join(format!("rtl-sim-trace-{}.vcd", std::process::id()));
    let mut c = RtlCore::new().unwrap();
    c.trace_to(&path).unwrap();
    c.step(&reset());
    for k in 0..200 {
        c.step(&inputs(k));
    }
    c.trace_close();
    let body = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(body.contains("$enddefinitions"));
    assert!(body.contains(" dac_x_o "), "top-level port traced");
    // Internals below the top: at least one submodule scope with its own registers.
    assert!(body.matches("$scope module").count() > 3, "submodule scopes traced");
    assert!(body.lines().filter(|l| l.starts_with('#')).count() >= 400, "two dumps per cycle");
    // 25 MHz: 40 ns per cycle under a 1 ns timescale, inputs at 40 k, the rising edge at 40 k + 20.
    assert!(body.contains("$timescale 1ns $end"), "1 ns timescale");
    let times: Vec<u64> = body.lines().filter_map(|l| l.strip_prefix('#')).map(|t| t.parse().unwrap()).collect();
    assert_eq!(&times[..4], &[0, 20, 40, 60], "dump times of the first two cycles");
    assert_eq!(*times.last().unwrap(), 200 * 40 + 20, "201 cycles traced, the last rising edge");
}

#[test]
fn trace_format_follows_the_build_and_the_file_name() {
    let mut c = RtlCore::new().unwrap();
    let other = if RtlCore::trace_format() == "VCD" { "x.fst" } else { "x.vcd" };
    let e = c.trace_to(&std::env::temp_dir().join(other)).unwrap_err();
    assert!(matches!(e, RtlError::TraceFormat { .. }), "{e}");
    assert!(e.to_string().contains("`fst` feature"), "the error names the feature: {e}");
}

#[test]
fn variants_not_built_are_an_error_naming_the_feature() {
    for v in Variant::ALL {
        match RtlCore::with_variant(v) {
            Ok(mut c) => {
                assert!(v.built(), "{v:?}");
                assert_eq!(c.step(&reset()), Outputs { task_ready: 1, ..Outputs::default() }, "{v:?} reset state");
            }
            Err(e) => {
                assert!(!v.built(), "{v:?}: {e}");
                assert!(e.to_string().contains("--features rtl-sim/variants"), "{e}");
            }
        }
    }
    assert!(Variant::Default.built());
    let e = RtlCore::with_options(rtl_sim::Options { rand_reset: RandReset::Random(0), ..Default::default() });
    assert!(matches!(e, Err(RtlError::Seed(0))), "seed 0 (Verilator: seed from the clock) is refused");
}

#[test]
fn trace_to_an_unwritable_path_is_an_error() {
    let mut c = RtlCore::new().unwrap();
    let e = c.trace_to(std::path::Path::new("/nonexistent-dir/x.vcd"));
    assert!(e.is_err());
}

/// The `fst` build: the same trace as FST (binary; checked for its header block and a plausible size).
fn fst_trace_is_written() {
    let path = std::env::temp_dir().join(format!("rtl-sim-trace-{}.fst", std::process::id()));
    let mut c = RtlCore::new().unwrap();
    c.trace_to(&path).unwrap();
    c.step(&reset());
    for k in 0..200 {
        c.step(&inputs(k));
    }
    c.trace_close();
    let body = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(body.first(), Some(&0u8), "FST files start with a header block (type 0)");
    assert!(body.len() > 1000, "FST trace of 201 cycles is only {} bytes", body.len());
}

#[test]
fn trace_to_mid_run_switches_to_the_traced_model_from_edge_0() {
    let ext = if RtlCore::trace_format() == "FST" { "fst" } else { "vcd" };
    let path = std::env::temp_dir().join(format!("rtl-sim-switch-{}.{ext}", std::process::id()));
    let mut c = RtlCore::new().unwrap();
    let mut plain = RtlCore::new().unwrap();
    assert!(!c.is_traced() || RtlCore::coverage_built(), "the default instance runs the untraced model");
    c.step(&reset());
    plain.step(&reset());
    for k in 0..100 {
        assert_eq!(c.step(&inputs(k)), plain.step(&inputs(k)), "edge {k}");
    }
    c.trace_to(&path).unwrap();
    assert!(c.is_traced());
    assert_eq!(c.cycles(), 101, "the switch keeps the edge count");
    for k in 100..200 {
        assert_eq!(c.step(&inputs(k)), plain.step(&inputs(k)), "edge {k} after the switch");
    }
    c.trace_close();
    if ext == "vcd" {
        let body = std::fs::read_to_string(&path).unwrap();
        let times: Vec<u64> = body.lines().filter_map(|l| l.strip_prefix('#')).map(|t| t.parse().unwrap()).collect();
        assert_eq!(&times[..2], &[0, 20], "the trace starts at edge 0, before trace_to was called");
        assert_eq!(*times.last().unwrap(), 200 * 40 + 20, "all 201 edges traced");
    }
    let _ = std::fs::remove_file(&path);

    // After the plain C++ loop the inputs are not known: a clear error naming the way out.
    let mut d = RtlCore::new().unwrap();
    d.plain_cpp_loop(&[reset()], 10);
    if !d.is_traced() {
        let e = d.trace_to(&path).unwrap_err();
        assert!(matches!(e, RtlError::TraceLate { cycles: 10 }), "{e}");
        assert!(e.to_string().contains("with_options_traced"), "{e}");
    }
    let mut t = RtlCore::with_options_traced(rtl_sim::Options::default()).unwrap();
    assert!(t.is_traced());
    t.plain_cpp_loop(&[reset()], 10);
    t.trace_to(&path).unwrap();
    t.trace_close();
    let _ = std::fs::remove_file(&path);
}

/// `step_batch` (one call into the shim per batch) is `step` edge by edge: the same outputs at every edge, the
/// same edge count and last outputs, whatever the batch boundaries.
#[test]
fn step_batch_equals_step_edge_by_edge() {
    let want = run(5_000);
    let ins: Vec<Inputs> = (0..5_000).map(inputs).collect();
    for chunk in [1, 7, 1024, 5_000] {
        let mut c = RtlCore::new().unwrap();
        c.step(&reset());
        let mut got = vec![Outputs::default(); ins.len()];
        for (i, o) in ins.chunks(chunk).zip(got.chunks_mut(chunk)) {
            c.step_batch(i, o);
        }
        assert_eq!(c.cycles(), 5_001, "chunk {chunk}");
        assert_eq!(c.outputs(), *want.last().unwrap(), "chunk {chunk}");
        if let Some(k) = (0..want.len()).find(|&k| got[k] != want[k]) {
            panic!("chunk {chunk}: edge {k} differs: {:?} vs {:?}", got[k], want[k]);
        }
    }
    assert!(want.iter().any(|o| o.res_valid == 1), "the stimulus produced results");
}

/// The plain C++ loop with the model's edge (one eval for scan_core's untraced model) and with two evals per edge
/// gives the same outputs: the same checksum over 20 000 edges of the task stimulus.
#[test]
fn plain_loop_one_eval_edge_equals_two_evals() {
    let tr: Vec<Inputs> = std::iter::once(reset()).chain((0..4_999).map(inputs)).collect();
    let sum = |evals: u32| RtlCore::new().unwrap().plain_cpp_loop_evals(&tr, 20_000, evals);
    if !RtlCore::coverage_built() {
        assert_eq!(RtlCore::new().unwrap().edge_evals().0, 1, "scan_core's untraced model takes the one-eval edge");
    }
    assert_eq!(sum(1), sum(2));
    // The checksum sees the outputs: a shorter run differs.
    assert_ne!(sum(1), RtlCore::new().unwrap().plain_cpp_loop_evals(&tr, 19_999, 1));
}
