//! The default regression stimulus: the seeded random streams of `tests/random.rs` (each with the cover points
//! it exists to reach) and a directed sequence for the corners no random stream reaches in reasonable time
//! (every counter to 65535, settle 65535, A = 16384, N = 16384). `tests/coverage.rs` runs all of it and fails
//! unless every cover point of [`crate::coverage::POINTS`] is hit.

use scan_iface::{enc28, HwTask, XfRegs, MODE_IMAGE, MODE_TRACK, REG_ERR_CLEAR};

use crate::coverage::Coverage;
use crate::driver::{ReadyPolicy, RegWrite};
use crate::lockstep::{Report, RunInfo};
use crate::source::SyntheticSource;
use crate::stimulus::StreamConfig;
use crate::{run_random_covered, Cosim, RandomRunStats};

/// One random stream of the regression.
#[derive(Clone, Debug)]
pub struct StreamSpec {
    pub name: &'static str,
    pub cfg: StreamConfig,
    pub seed: u64,
    pub cycles: u64,
    /// The stream must accept at least this many tasks (per unit of `SCAN_CYCLES_SCALE`).
    pub min_tasks: u64,
    /// Cover points this stream exists to reach: its test fails if one is missed.
    pub must_hit: &'static [&'static str],
}

/// The random streams of the default regression.
pub fn streams() -> Vec<StreamSpec> {
    vec![
        StreamSpec {
            name: "random_mixed_stream",
            cfg: StreamConfig::default(),
            seed: 1,
            cycles: 400_000,
            min_tasks: 2000,
            must_hit: &[
                "engine.jump_from_idle",
                "engine.jump_settle_0",
                "engine.settle",
                "engine.step",
                "engine.continue_from_idle",
                "engine.continue_after_finish",
                "engine.final_step",
                "engine.back_to_back_jump",
                "task.mode_track",
                "task.mode_image",
                "task.mode_both",
                "task.mode_0",
                "task.invalid.n_0",
                "task.invalid.n_over_16384",
                "task.invalid.avg_over_14",
                "task.settle.201_65534",
                "delay.line_at_0",
                "delay.changed_between_lines",
                "delay.write_accepted",
                "delay.refused_busy",
                "err.sat.raised",
                "sat.x_low.middle_sample",
                "sat.x_high.middle_sample",
                "sat.y_low.middle_sample",
                "sat.y_high.middle_sample",
                "sat.continue_after_saturating_final_step",
                "adc.rail_0",
                "adc.rail_16383",
                "record.flag_rail",
                "xf.commit_general_matrix",
                "xf.commit_centre_ne_offset",
            ],
        },
        StreamSpec {
            name: "random_long_lines_heavy_averaging",
            cfg: StreamConfig {
                max_n: 2048,
                max_avg_log2: 6,
                max_settle: 200,
                big_per_mille: 30,
                big_max_samples: 1 << 16,
                long_settle_per_mille: 30,
                long_settle_max: 65535,
                ..StreamConfig::default()
            },
            seed: 2,
            cycles: 1_000_000,
            min_tasks: 50,
            must_hit: &[
                "task.n.257_2048",
                "task.n.2049_16383",
                "task.cross.image_x_n_over_2048",
                "task.a.2_128",
                "task.a.256_8192",
                "task.settle.1_200",
                "task.settle.201_65534",
                "fifo.pix.full",
            ],
        },
        StreamSpec {
            name: "random_connected_paths_and_short_lines",
            cfg: StreamConfig {
                max_n: 8,
                max_avg_log2: 1,
                max_settle: 2,
                continue_per_mille: 700,
                overflow_per_mille: 40,
                ..StreamConfig::default()
            },
            seed: 3,
            cycles: 300_000,
            min_tasks: 5000,
            must_hit: &[
                "engine.continue_after_finish",
                "engine.back_to_back_jump",
                "engine.final_step_after_invalid",
                "task.cross.continue_x_track",
                "task.cross.continue_x_image",
                "task.cross.continue_x_both",
                "task.n.1",
                "task.n.2_16",
                "fifo.task.full",
                "fifo.task.push_and_pop",
                "sat.x_low.last_sample",
                "sat.x_high.last_sample",
                "sat.y_low.last_sample",
                "sat.y_high.last_sample",
                "sat.both_axes_one_step",
                "sat.final_step",
                "sat.continue_after_saturating_final_step",
            ],
        },
        StreamSpec {
            name: "random_heavy_backpressure_and_errors",
            cfg: StreamConfig {
                invalid_per_mille: 100,
                overflow_per_mille: 100,
                regwrite_per_mille: 20,
                resets_per_million: 50,
                image_per_mille: 700,
                rail_per_mille: 3,
                policy: ReadyPolicy { res_ready_per_mille: 150, pix_ready_per_mille: 300 },
                ..StreamConfig::default()
            },
            seed: 4,
            cycles: 300_000,
            min_tasks: 1000,
            must_hit: &[
                "fifo.res.backpressure",
                "fifo.res.push_and_pop",
                "fifo.pix.full",
                "fifo.pix.backpressure",
                "fifo.pix.push_and_pop",
                "fifo.pix.drop_while_popping",
                "credit.exhausted_wait",
                "credit.invalid_head_waits",
                "err.pixdrop.raised",
                "err.pixdrop.cleared",
                "err.badtask.raised",
                "err.badtask.cleared",
                "err.cfgerr.raised",
                "err.cfgerr.cleared",
                "err.sat.cleared",
                "record.flag_sat",
                "record.flag_pixdrop",
                "reg.err_clear_refused",
                "reg.xf_coef_refused",
                "reg.xf_centre_refused",
                "reg.xf_offset_refused",
                "reg.xf_commit_refused",
                "reg.reserved_address",
                "reset.engine_active",
                "reset.lines_in_flight",
                "reset.tasks_queued",
                "reset.outputs_pending",
            ],
        },
        StreamSpec {
            name: "random_transform_updates_and_positions",
            // Frequent transform programs (rotations, arbitrary matrices) between and during tasks, and raw
            // tasks anywhere in the range that the transform may clamp.
            cfg: StreamConfig {
                regwrite_per_mille: 40,
                transform_per_mille: 800,
                unchecked_per_mille: 30,
                ..StreamConfig::default()
            },
            seed: 5,
            cycles: 200_000,
            min_tasks: 1000,
            must_hit: &[
                "xf.commit_idle",
                "xf.commit_scanning",
                "xf.commit_non_identity",
                "xf.commit_general_matrix",
                "xf.commit_centre_ne_offset",
                "err.xfsat.raised",
                "err.xfsat.cleared",
                "cnt.xfsat.incremented",
                "record.flag_xfsat",
            ],
        },
        StreamSpec {
            name: "random_idle_gaps_and_delay_changes",
            // Often idle between tasks, so that DELAY writes are accepted and the beam delay changes between
            // lines (0, 1, 63 and others).
            cfg: StreamConfig { idle_gap_per_mille: 300, gap_delay_per_mille: 900, ..StreamConfig::default() },
            seed: 6,
            cycles: 300_000,
            min_tasks: 1000,
            must_hit: &[
                "delay.line_at_0",
                "delay.line_at_1",
                "delay.line_at_63",
                "delay.changed_between_lines",
                "delay.write_accepted",
                "delay.refused_busy",
                "delay.refused_over_63",
                "engine.jump_from_idle",
                "engine.continue_from_idle",
                "fifo.task.drained",
                "fifo.res.drained",
                "fifo.pix.drained",
            ],
        },
        StreamSpec {
            name: "random_refinement_programs",
            // Idle gaps that program the refinement unit (template, REF_CFG with random EN, H, B) between lines
            // with A = 1 ..= 32, so that lines are refined (A >= K) and fall back (A < K); random register
            // writes hit the REF_* registers while busy too.
            cfg: StreamConfig {
                max_n: 300,
                max_avg_log2: 5,
                idle_gap_per_mille: 250,
                gap_delay_per_mille: 500,
                refine_per_mille: 600,
                overflow_per_mille: 40,
                rail_per_mille: 3,
                regwrite_per_mille: 5,
                resets_per_million: 40,
                ..StreamConfig::default()
            },
            seed: 7,
            cycles: 400_000,
            min_tasks: 300,
            must_hit: &[
                "ref.cfg.enable",
                "ref.cfg.disable_after_enable",
                "ref.cfg.refused_busy",
                "ref.cfg.refused_high_bits",
                "ref.taddr.accepted",
                "ref.taddr.refused_busy",
                "ref.taddr.refused_over_255",
                "ref.tdata.written_idle",
                "ref.tdata.refused_busy",
                "ref.tdata.taddr_wraps",
                "ref.line.refined",
                "ref.line.a_below_k",
                "ref.line.disabled",
                "ref.line.enabled_no_track",
                "ref.line.refined_h_0",
                "ref.line.refined_h_15",
                "ref.line.refined_a_1",
                "ref.line.refined_a_eq_k_rounded",
                "ref.line.refined_continue",
                "ref.line.refined_with_image",
                "ref.line.refined_delay_over_0",
                "ref.line.template_end_inside",
                "ref.line.template_beyond_line",
                "ref.kstar.lowest",
                "ref.kstar.middle",
                "ref.kstar.highest",
                "ref.kstar.tie",
                "ref.record.rail",
                "ref.record.not_refined_en",
                "ref.record.sat",
                "ref.reset.refined_line_in_flight",
            ],
        },
    ]
}

/// Run one stream of the regression (its length multiplied by `scale`), with coverage.
pub fn run_stream(s: &StreamSpec, seed: u64, scale: u64) -> (Report, RandomRunStats, Coverage) {
    let info = RunInfo {
        name: s.name.into(),
        seed,
        replay: format!(
            "SCAN_SEED={seed} SCAN_CYCLES_SCALE={scale} cargo test --release -p scan-testbench --test random -- {} --exact",
            s.name
        ),
    };
    run_random_covered(s.cfg.clone(), seed, s.cycles * scale, info)
}

/// The directed corners of the regression, in lockstep with coverage: every counter driven to 65535 and one
/// event beyond (held), ERR_CLEAR and an event at one edge, settle 65535, A = 16384, N = 16384 imaged, a
/// continue task after a saturating final step, a full result FIFO, and a reset in the middle of a scan with records pending.
/// About 270 k cycles.
pub fn run_directed_corners() -> (Report, Coverage) {
    let info = RunInfo {
        name: "directed_corners".into(),
        seed: 0,
        replay: "cargo test --release -p scan-testbench --test coverage".into(),
    };
    let mut c = Cosim::rtl_vs_golden(SyntheticSource::new(11, 0), info);
    let mut cov = Coverage::new();
    let task = |x: u32, dx: i64, n: u16, avg: u8, mode: u8, cont: bool| HwTask {
        x,
        y: 8192 << 14,
        dx: enc28(dx),
        dy: 0,
        n,
        avg,
        settle: 0,
        thresh: 2000,
        id: n as u8,
        mode,
        cont,
    };
    let run = |c: &mut Cosim<SyntheticSource>, cov: &mut Coverage, n: u64| {
        for _ in 0..n {
            c.step_covered(cov);
        }
    };
    let idle = |c: &mut Cosim<SyntheticSource>, cov: &mut Coverage, max: u64| {
        for _ in 0..max {
            let o = *c.outputs();
            if c.drv.queued() == 0 && c.drv.regs_queued() == 0 && o.busy == 0 && o.res_valid == 0 {
                return;
            }
            c.step_covered(cov);
        }
        panic!("directed corners: core not idle after {max} cycles");
    };
    let reg = |c: &mut Cosim<SyntheticSource>, addr: u8, data: u32| {
        let e = c.drv.cycle();
        c.drv.push_reg(RegWrite { at_cycle: e, addr, data });
    };

    // Phase A: SAT, PIXDROP and XFSAT to 65535. The transform shifts x by -20000 LSB, so every code clamps (an
    // XFSAT event on every edge); five imaged lines of 16384 pixels run from x = 0 towards -inf (every step
    // saturates: 81920 events); the pixel consumer never reads (81904 drops).
    let shift = XfRegs { offset: (-20000, 0), ..XfRegs::identity() };
    for (addr, data) in shift.writes() {
        reg(&mut c, addr, data);
    }
    c.drv.policy = ReadyPolicy { res_ready_per_mille: 1000, pix_ready_per_mille: 0 };
    c.drv.push_task(task(0, -(1 << 14), 16384, 0, MODE_IMAGE | MODE_TRACK, false));
    for _ in 0..4 {
        c.drv.push_task(task(0, -(1 << 14), 16384, 0, MODE_IMAGE, true));
    }
    run(&mut c, &mut cov, 1000);
    reg(&mut c, REG_ERR_CLEAR, 0x1); // clear SAT while it counts on every edge: 1 after the edge
    idle(&mut c, &mut cov, 100_000);
    c.drv.policy = ReadyPolicy::default();
    run(&mut c, &mut cov, 20);
    reg(&mut c, REG_ERR_CLEAR, 0x1f);
    for (addr, data) in XfRegs::identity().writes() {
        reg(&mut c, addr, data);
    }
    run(&mut c, &mut cov, 20);
    reg(&mut c, REG_ERR_CLEAR, 0x1f);
    run(&mut c, &mut cov, 4);

    // Phase B: BADTASK and CFGERR to 65535 and beyond: 65600 invalid tasks (one popped per edge) and as many
    // writes to a reserved address.
    for k in 0..65_600u32 {
        let mut t = task(100 << 14, 0, 0, 0, MODE_IMAGE, false);
        t.id = k as u8;
        c.drv.push_task(t);
        reg(&mut c, 0xB, k);
    }
    idle(&mut c, &mut cov, 70_000);
    reg(&mut c, REG_ERR_CLEAR, 0xf);
    run(&mut c, &mut cov, 4);

    // Phase C: the longest settle, the heaviest averaging, the longest imaged line.
    let mut t = task(4000 << 14, 1 << 10, 1, 0, MODE_TRACK, false);
    t.settle = 65535;
    c.drv.push_task(t);
    c.drv.push_task(task(5000 << 14, 1 << 6, 1, 14, MODE_TRACK, false));
    c.drv.push_task(task(100 << 14, 1 << 13, 16384, 0, MODE_IMAGE | MODE_TRACK, false));
    idle(&mut c, &mut cov, 120_000);

    // Phase D: a continue task after a saturating final step (x from 0.5 LSB down by 1 LSB per sample, 2 x 2
    // samples: steps 1..3 and the final step saturate, the last of them is sample 0 of the continue task).
    c.drv.push_task(task(1 << 13, -(1 << 14), 2, 1, MODE_TRACK, false));
    c.drv.push_task(task(0, 1 << 14, 3, 0, MODE_TRACK, true));
    idle(&mut c, &mut cov, 100);

    // Phase E: result backpressure (section 10): with the consumer stalled, four TRACK records fill the result
    // FIFO; the fifth task waits for a credit until the consumer reads again.
    c.drv.policy = ReadyPolicy { res_ready_per_mille: 0, pix_ready_per_mille: 1000 };
    for k in 0..5 {
        c.drv.push_task(task((6000 + 10 * k) << 14, 1 << 12, 2, 0, MODE_TRACK, false));
    }
    run(&mut c, &mut cov, 60);
    c.drv.policy = ReadyPolicy::default();
    idle(&mut c, &mut cov, 100);

    // Phase F: reset in the middle of a scan, with a record waiting in the result FIFO and tasks queued.
    c.drv.policy = ReadyPolicy { res_ready_per_mille: 0, pix_ready_per_mille: 0 };
    c.drv.push_task(task(3000 << 14, 1 << 12, 4, 0, MODE_TRACK | MODE_IMAGE, false));
    for _ in 0..3 {
        c.drv.push_task(task(3000 << 14, 1 << 12, 64, 0, MODE_TRACK | MODE_IMAGE, false));
    }
    run(&mut c, &mut cov, 40);
    let e = c.drv.cycle();
    c.drv.clear_tasks();
    c.drv.push_reset(e);
    c.drv.policy = ReadyPolicy::default();
    run(&mut c, &mut cov, 10);
    (c.finish(), cov)
}

/// The whole default regression: every stream at `scale` times its length, then the directed corners.
/// Returns the per-run reports and the merged coverage.
pub fn run_all(scale: u64) -> (Vec<(String, Report, Coverage)>, Coverage) {
    let mut runs = Vec::new();
    let mut total = Coverage::new();
    for s in streams() {
        let (r, _, cov) = run_stream(&s, s.seed, scale);
        total.merge(&cov);
        runs.push((s.name.to_string(), r, cov));
    }
    let (r, cov) = run_directed_corners();
    total.merge(&cov);
    runs.push(("directed_corners".to_string(), r, cov));
    (runs, total)
}
