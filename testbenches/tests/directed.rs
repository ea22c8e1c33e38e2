//! Directed tests: each scenario of rtl/SPEC.md with expectations worked out by hand from the spec (timing
//! diagrams of section 10, closed-form sums), checked on the RTL's outputs, while the lockstep checker compares
//! every output of RTL and golden model every cycle.

mod common;

use common::{dac, raw_task, Tb};
use scan_iface::*;
use scan_testbench::source::{FnSource, SequenceSource};

fn constant(v: u16) -> SequenceSource {
    SequenceSource::new(vec![v])
}

#[test]
fn n1_a1_single_pixel_and_result_timing() {
    let mut tb = Tb::new("n1_a1_single_pixel_and_result_timing", constant(1000));
    tb.task(raw_task(100.0, 200.0, 0.25, 0.0, 1, 0, 0, 10));
    tb.run(20);
    let a = tb.accepted(0);
    let j = a + 1 + XF_LATENCY; // popped the edge after it reaches the FIFO head, on the DAC 3 edges later
    assert_eq!(dac(tb.out(j)), (100, 200), "sample 0 shown after the pop edge (settle 0)");
    assert_eq!(tb.out(j + 1).dac_x, 100, "final step to 100.25 keeps code 100");
    // D = 0: the only sample pairs with adc at j+1; pixel complete f = j+1, record pushed at f+4.
    let f = j + 1;
    assert_eq!(tb.out(f + 3).res_valid, 0, "record must not appear before f+4");
    let r = ResultRecord::from_outputs(tb.out(f + 4)).expect("record visible after edge f+4");
    assert_eq!(
        r,
        ResultRecord {
            id: 0x5a,
            sw: 0,
            sv: 990,
            pmin: 1000,
            pmax: 1000,
            count: 1,
            nabove: 1,
            flags: 0,
            ..Default::default()
        }
    );
    assert_eq!(tb.out(j).busy, 1);
    let idle = tb.first_edge(j, |o| o.busy == 0).unwrap();
    assert_eq!(idle, f + 4, "busy until the line completes at f+4");
    tb.assert_lockstep();
}

#[test]
fn jump_settle_stepping_final_step() {
    let mut tb = Tb::new("jump_settle_stepping_final_step", constant(500));
    tb.task(raw_task(1000.0, 3000.0, 1.0, -1.0, 3, 0, 2, 0));
    tb.run(20);
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    let xs: Vec<u16> = (j..j + 7).map(|e| tb.out(e).dac_x).collect();
    let ys: Vec<u16> = (j..j + 7).map(|e| tb.out(e).dac_y).collect();
    // After j, j+1: settle at S; samples S, S+d, S+2d after j+2..j+4; final step S+3d after j+5; rest.
    assert_eq!(xs, vec![1000, 1000, 1000, 1001, 1002, 1003, 1003]);
    assert_eq!(ys, vec![3000, 3000, 3000, 2999, 2998, 2997, 2997]);
    tb.assert_lockstep();
}

#[test]
fn zero_settle_first_sample_at_pop_edge() {
    let mut tb = Tb::new("zero_settle_first_sample_at_pop_edge", constant(500));
    tb.task(raw_task(20.0, 30.0, 2.0, 0.0, 2, 0, 0, 0));
    tb.run(12);
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    assert_eq!(tb.out(j - 1).dac_x, 0, "beam still at the reset position before the pop");
    assert_eq!(tb.out(j).dac_x, 20);
    assert_eq!(tb.out(j + 1).dac_x, 22);
    assert_eq!(tb.out(j + 2).dac_x, 24);
    tb.assert_lockstep();
}

/// A value unique to each edge, so that the pairing of samples and ADC codes is visible in the sums.
fn by_edge(e: u64) -> u16 {
    (100 + (e * 37) % 9000) as u16
}

#[test]
fn beam_delay_pairs_sample_with_adc_of_e_plus_1_plus_d() {
    for d in [0u64, 1, 5, 63] {
        let name = format!("beam_delay_d{d}");
        let mut tb = Tb::new(&name, FnSource::new(by_edge));
        tb.reg(REG_DELAY, d as u32);
        tb.run(3);
        assert_eq!(tb.out(tb.edge() - 1).delay as u64, d);
        tb.task(raw_task(500.0, 500.0, 1.0, 0.0, 4, 0, 0, 150));
        tb.run(90);
        let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
                                                 // Sample k is shown after j+k and pairs with the ADC code set before edge j+k+1+d, which the FnSource
                                                 // produced for that edge.
        let p: Vec<u64> = (0..4).map(|k| by_edge(j + k + 1 + d) as u64).collect();
        let t: Vec<u64> = p.iter().map(|&v| v.saturating_sub(150)).collect();
        let f = j + 3 + 1 + d;
        assert_eq!(tb.out(f + 3).res_valid, 0, "{name}");
        let r = ResultRecord::from_outputs(tb.out(f + 4)).unwrap_or_else(|| panic!("{name}: no record at f+4"));
        assert_eq!(r.sv as u64, t.iter().sum::<u64>(), "{name}");
        assert_eq!(r.sw, t.iter().enumerate().map(|(i, v)| i as u64 * v).sum::<u64>(), "{name}");
        assert_eq!(r.pmin as u64, *p.iter().min().unwrap(), "{name}");
        assert_eq!(r.pmax as u64, *p.iter().max().unwrap(), "{name}");
        assert_eq!(r.nabove as usize, p.iter().filter(|&&v| v > 150).count(), "{name}");
        tb.assert_lockstep();
    }
}

#[test]
fn averaging_floors_the_mean() {
    // D = 0, A = 4: pixel i uses the ADC codes of edges j+4i+1 .. j+4i+4.
    let vals = [10u16, 11, 11, 11, 200, 201, 202, 204, 7, 7, 7, 8];
    let mut tb = Tb::new("averaging_floors_the_mean", FnSource::new(move |e| 1000 + (e % 12) as u16));
    tb.task(raw_task(10.0, 10.0, 0.25, 0.0, 3, 2, 0, 0));
    tb.run(40);
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    let adc = |e: u64| 1000 + e % 12;
    let p: Vec<u64> = (0..3).map(|i| (1..=4).map(|k| adc(j + 4 * i + k)).sum::<u64>() / 4).collect();
    let f = j + 12;
    let r = ResultRecord::from_outputs(tb.out(f + 4)).expect("record at f+4");
    assert_eq!(r.sv as u64, p.iter().sum::<u64>());
    assert_eq!(r.sw, p[1] + 2 * p[2]);
    assert_eq!(r.count, 3);
    // Independent check of floor() with a sequence whose sums are not multiples of 4.
    let mut tb2 = Tb::new("averaging_floor_sequence", FnSource::new(move |e| vals[(e % 12) as usize]));
    tb2.run(11); // edges 1..=11; the task reaches the FIFO at edge 12 and is popped at 13 ...
    tb2.task(raw_task(10.0, 10.0, 0.0, 0.0, 3, 2, 0, 0));
    tb2.run(40);
    let j2 = tb2.accepted(0) + 1 + XF_LATENCY;
    let q: Vec<u64> =
        (0..3).map(|i| (1..=4).map(|k| vals[((j2 + 4 * i + k) % 12) as usize] as u64).sum::<u64>() / 4).collect();
    let r2 = ResultRecord::from_outputs(tb2.out(j2 + 12 + 4)).expect("record");
    assert_eq!((r2.pmin as u64, r2.pmax as u64), (*q.iter().min().unwrap(), *q.iter().max().unwrap()));
    tb.assert_lockstep();
    tb2.assert_lockstep();
}

#[test]
fn maximum_n_full_scale_sums_do_not_overflow() {
    // N = 16384, A = 1, every code 16383 (a rail), T = 0: sv = N*16383, sw = 16383 * N(N-1)/2.
    let mut tb = Tb::new("maximum_n_full_scale_sums_do_not_overflow", constant(16383));
    tb.task(raw_task(4096.0, 100.0, 0.5, 0.0, 16384, 0, 0, 0));
    tb.run(16384 + 40);
    tb.assert_lockstep(); // first, so that a divergence is reported as such before the closed-form checks
    let r = tb.c.drv.log.results.first().map(|r| r.1);
    let r = r.or_else(|| ResultRecord::from_outputs(tb.out(tb.edge() - 1))).expect("a record");
    let n: u64 = 16384;
    assert_eq!(r.sv as u64, n * 16383);
    assert_eq!(r.sw, 16383 * n * (n - 1) / 2);
    assert_eq!(r.count as u64, n);
    assert_eq!(r.flags, RFLAG_RAIL, "16383 is the top rail");
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    assert_eq!(tb.out(j + 16384).dac_x, 4096 + 8192, "final step at start + N*A*d");
    tb.assert_lockstep();
}

#[test]
fn maximum_avg_single_pixel() {
    // N = 1, A = 16384, codes alternate 1000/1003 by edge: mean 1001.5, floored to 1001.
    let mut tb = Tb::new("maximum_avg_single_pixel", FnSource::new(|e| if e % 2 == 0 { 1000 } else { 1003 }));
    tb.task(raw_task(8000.0, 8000.0, 0.0, 1.0 / 16384.0, 1, 14, 0, 1000));
    tb.run(16384 + 40);
    let r = tb.c.drv.log.results.first().map(|r| r.1).expect("record");
    assert_eq!((r.pmin, r.pmax, r.sv, r.sw, r.count), (1001, 1001, 1, 0, 1));
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    assert_eq!(tb.out(j + 16384).dac_y, 8001, "16384 steps of 2^-14 LSB = exactly 1 LSB");
    tb.assert_lockstep();
}

#[test]
fn back_to_back_jump_replaces_final_step() {
    let mut tb = Tb::new("back_to_back_jump_replaces_final_step", constant(700));
    tb.task(raw_task(100.0, 100.0, 1.0, 0.0, 3, 0, 0, 0));
    tb.task(raw_task(900.0, 50.0, 1.0, 0.0, 2, 0, 1, 0));
    tb.run(30);
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    let xs: Vec<u16> = (j..j + 8).map(|e| tb.out(e).dac_x).collect();
    // A: 100 101 102, B popped at L+1 = j+3: jump to 900 (settle 1), samples 900 901, final 902.
    assert_eq!(xs, vec![100, 101, 102, 900, 900, 901, 902, 902]);
    assert_eq!(tb.c.drv.log.results.len(), 2);
    tb.assert_lockstep();
}

#[test]
fn continue_flag_connects_paths_without_repeat() {
    let mut tb = Tb::new("continue_flag_connects_paths_without_repeat", constant(700));
    tb.task(raw_task(100.0, 100.0, 1.0, 0.0, 3, 0, 0, 0));
    let mut c = raw_task(0.0, 0.0, 2.0, 1.0, 2, 0, 9, 0);
    c.cont = true; // start and settle are ignored
    c.x = 5000 << 14;
    tb.task(c);
    tb.run(30);
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    let xs: Vec<(u16, u16)> = (j..j + 7).map(|e| dac(tb.out(e))).collect();
    // A: 100 101 102; C at L+1: s0 = A's final step 103, then 105, final step 107.
    assert_eq!(xs, vec![(100, 100), (101, 100), (102, 100), (103, 100), (105, 101), (107, 102), (107, 102)]);
    tb.assert_lockstep();
}

#[test]
fn continue_from_idle_starts_at_rest_position() {
    let mut tb = Tb::new("continue_from_idle_starts_at_rest_position", constant(700));
    tb.task(raw_task(100.0, 100.0, 1.0, 0.0, 3, 0, 0, 0));
    tb.run(30);
    let mut c = raw_task(0.0, 0.0, 1.0, 0.0, 2, 0, 0, 0);
    c.cont = true;
    tb.task(c);
    tb.run(20);
    let j = tb.accepted(1) + 1 + XF_LATENCY;
    assert_eq!(tb.out(j - 1).dac_x, 103, "resting at A's end");
    assert_eq!(tb.out(j).dac_x, 103, "continue from idle: sample 0 is the current position, no step");
    assert_eq!(tb.out(j + 1).dac_x, 104);
    assert_eq!(tb.out(j + 2).dac_x, 105);
    tb.assert_lockstep();
}

#[test]
fn result_backpressure_holds_tasks_and_fills_the_task_fifo() {
    let mut tb = Tb::new("result_backpressure_holds_tasks_and_fills_the_task_fifo", constant(700));
    tb.c.drv.policy.res_ready_per_mille = 0;
    for k in 0..10 {
        tb.task(raw_task(100.0 + 10.0 * k as f64, 100.0, 0.0, 0.0, 1, 0, 0, 0));
    }
    tb.run(60);
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(o.res_valid, 1);
    // 4 tasks executed (credits), 4 waiting in the task FIFO, 2 still with the driver.
    assert_eq!(tb.c.drv.log.tasks.len(), 8);
    assert_eq!(o.task_ready, 0, "task FIFO full");
    assert_eq!(o.dac_x, 130, "the fifth task (x = 140) must not start");
    // Release one result: pop at edge e, the fifth task is popped at e+1.
    tb.c.drv.policy.res_ready_per_mille = 1000;
    let e = tb.edge();
    tb.step();
    tb.c.drv.policy.res_ready_per_mille = 0;
    tb.run(5);
    assert_eq!(tb.c.drv.log.results.len(), 1);
    assert_eq!(tb.out(e + XF_LATENCY).dac_x, 130);
    assert_eq!(tb.out(e + 1 + XF_LATENCY).dac_x, 140, "fifth task popped the edge after the credit returned");
    tb.c.drv.policy.res_ready_per_mille = 1000;
    tb.run_until_idle(200);
    assert_eq!(tb.c.drv.log.results.len(), 10, "no result lost under backpressure");
    tb.assert_lockstep();
}

#[test]
fn task_fifo_full_deasserts_ready() {
    let mut tb = Tb::new("task_fifo_full_deasserts_ready", constant(700));
    tb.task(raw_task(100.0, 100.0, 0.0, 0.0, 1000, 0, 0, 0));
    for _ in 0..6 {
        tb.task(raw_task(200.0, 100.0, 0.0, 0.0, 1, 0, 0, 0));
    }
    tb.run(30);
    assert_eq!(tb.out(tb.edge() - 1).task_ready, 0);
    assert_eq!(tb.c.drv.log.tasks.len(), 1 + TASK_DEPTH, "one executing + TASK_DEPTH queued");
    tb.run_until_idle(3000);
    assert_eq!(tb.c.drv.log.results.len(), 7);
    tb.assert_lockstep();
}

#[test]
fn saturation_high_flags_counts_and_never_wraps() {
    let mut tb = Tb::new("saturation_high_flags_counts_and_never_wraps", constant(700));
    // x from 16383.0 by +0.5: P1 = 16383.5, then P2, P3, P4 and the final step saturate: 4 saturating steps.
    tb.task(raw_task(16383.0, 10.0, 0.5, 0.0, 5, 0, 0, 0));
    tb.run(30);
    let j = tb.accepted(0) + 1 + XF_LATENCY; // first sample on the DAC (SPEC 5, 12)
    for e in j..j + 8 {
        assert_eq!(tb.out(e).dac_x, 16383, "edge {e}: saturated, never wrapped");
    }
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(o.err & ERR_SAT, ERR_SAT);
    assert_eq!(o.cnt_sat, 4);
    let r = tb.c.drv.log.results[0].1;
    assert_eq!(r.flags & RFLAG_SAT, RFLAG_SAT);
    tb.assert_lockstep();
}

#[test]
fn saturation_low_and_record_flag_only_for_samples() {
    let mut tb = Tb::new("saturation_low_and_record_flag_only_for_samples", constant(700));
    // x from 1.0 by -0.5: samples 1.0, 0.5, final step 0.0 (exact, no saturation) -> no flag at all.
    tb.task(raw_task(1.0, 10.0, -0.5, 0.0, 2, 0, 0, 0));
    // from 0.75 by -0.5: samples 0.75, 0.25, final step would be -0.25 -> saturates (final step only).
    tb.task(raw_task(0.75, 10.0, -0.5, 0.0, 2, 0, 0, 0));
    tb.run(40);
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(o.cnt_sat, 1);
    assert_eq!(tb.c.drv.log.results[0].1.flags & RFLAG_SAT, 0);
    assert_eq!(tb.c.drv.log.results[1].1.flags & RFLAG_SAT, 0, "final step is not a sample of the line");
    assert_eq!(o.dac_x, 0);
    tb.assert_lockstep();
}

#[test]
fn invalid_tasks_are_dropped_and_counted() {
    let mut tb = Tb::new("invalid_tasks_are_dropped_and_counted", constant(700));
    tb.task(raw_task(100.0, 100.0, 0.0, 0.0, 0, 0, 0, 0));
    tb.task(raw_task(100.0, 100.0, 0.0, 0.0, 16385, 0, 0, 0));
    tb.task(raw_task(100.0, 100.0, 0.0, 0.0, 1, 15, 0, 0));
    tb.task(raw_task(300.0, 100.0, 0.0, 0.0, 1, 0, 0, 0));
    tb.run(40);
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(o.err & ERR_BADTASK, ERR_BADTASK);
    assert_eq!(o.cnt_badtask, 3);
    assert_eq!(tb.c.drv.log.results.len(), 1, "only the valid task produces a record");
    assert_eq!(o.dac_x, 300);
    tb.assert_lockstep();
}

#[test]
fn config_errors_and_err_clear() {
    let mut tb = Tb::new("config_errors_and_err_clear", constant(700));
    tb.reg(REG_DELAY, 7);
    tb.run(2);
    tb.reg(REG_DELAY, 64); // out of range
    tb.run(1);
    tb.reg(0xC, 1); // reserved
    tb.run(1);
    tb.reg(REG_ERR_CLEAR, 0x20); // bits above 4
    tb.run(1);
    tb.task(raw_task(100.0, 100.0, 0.0, 0.0, 50, 0, 0, 0));
    tb.run(5);
    tb.reg(REG_DELAY, 3); // while busy
    tb.run(3);
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(o.delay, 7, "refused writes never change the register");
    assert_eq!(o.err, ERR_CFGERR);
    assert_eq!(o.cnt_cfgerr, 4);
    tb.run_until_idle(200);
    tb.reg(REG_ERR_CLEAR, ERR_CFGERR as u32);
    tb.run(2);
    let o = *tb.out(tb.edge() - 1);
    assert_eq!((o.err, o.cnt_cfgerr), (0, 0));
    tb.assert_lockstep();
}

#[test]
fn clear_and_event_at_the_same_edge_keeps_the_event() {
    let mut tb = Tb::new("clear_and_event_at_the_same_edge_keeps_the_event", constant(700));
    tb.reg(0x9, 0);
    tb.run(2);
    // CFGERR event from a bad ERR_CLEAR is impossible at the same edge as a good one; use BADTASK instead:
    // the bad task is accepted at edge a and popped at a+1, where the clear is applied too.
    tb.task(raw_task(0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0));
    tb.step(); // accepted at this edge
    tb.reg(REG_ERR_CLEAR, (ERR_BADTASK | ERR_CFGERR) as u32);
    tb.step(); // popped (BADTASK event) and cleared at this edge
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(tb.accepted(0) + 2, tb.edge());
    assert_eq!(o.err, ERR_BADTASK, "clear applies first, then the event of the same edge");
    assert_eq!(o.cnt_badtask, 1);
    assert_eq!(o.cnt_cfgerr, 0);
    tb.assert_lockstep();
}

#[test]
fn pixel_fifo_overflow_drops_counts_and_flags() {
    let mut tb = Tb::new("pixel_fifo_overflow_drops_counts_and_flags", FnSource::new(|e| (e % 5000) as u16 + 1));
    tb.c.drv.policy.pix_ready_per_mille = 0;
    let mut t = raw_task(100.0, 100.0, 1.0, 0.0, 20, 0, 0, 0);
    t.mode = MODE_TRACK | MODE_IMAGE;
    tb.task(t);
    tb.run(60);
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(o.cnt_pixdrop, 20 - PIX_DEPTH as u16);
    assert_eq!(o.err & ERR_PIXDROP, ERR_PIXDROP);
    assert_eq!(tb.c.drv.log.results[0].1.flags & RFLAG_PIXDROP, RFLAG_PIXDROP);
    tb.c.drv.policy.pix_ready_per_mille = 1000;
    tb.run(30);
    let px: Vec<u16> = tb.c.drv.log.pixels.iter().map(|p| p.1.index).collect();
    assert_eq!(px, (0..PIX_DEPTH as u16).collect::<Vec<_>>(), "the first PIX_DEPTH pixels survive, in order");
    tb.assert_lockstep();
}

#[test]
fn image_stream_carries_index_id_and_last() {
    let mut tb = Tb::new("image_stream_carries_index_id_and_last", FnSource::new(|e| (e % 3000) as u16 + 1));
    let mut t = raw_task(100.0, 100.0, 1.0, 0.0, 6, 1, 0, 0);
    t.mode = MODE_IMAGE;
    t.id = 0x33;
    tb.task(t);
    tb.run(60);
    let px: Vec<_> = tb.c.drv.log.pixels.iter().map(|p| p.1).collect();
    assert_eq!(px.len(), 6);
    assert!(tb.c.drv.log.results.is_empty(), "IMAGE-only lines emit no record");
    for (i, p) in px.iter().enumerate() {
        assert_eq!((p.index as usize, p.id, p.last), (i, 0x33, i == 5));
    }
    tb.assert_lockstep();
}

#[test]
fn rail_flag_on_zero_code() {
    let mut tb = Tb::new("rail_flag_on_zero_code", FnSource::new(|e| if e % 7 == 0 { 0 } else { 5000 }));
    tb.task(raw_task(100.0, 100.0, 1.0, 0.0, 10, 0, 0, 0));
    tb.run(40);
    assert_eq!(tb.c.drv.log.results[0].1.flags, RFLAG_RAIL);
    tb.assert_lockstep();
}

#[test]
fn counters_saturate_at_65535() {
    let mut tb = Tb::new("counters_saturate_at_65535", constant(700));
    for _ in 0..65540 {
        tb.task(raw_task(0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0));
    }
    tb.run(65540 * 2 + 50);
    let o = *tb.out(tb.edge() - 1);
    assert_eq!(tb.c.drv.queued(), 0);
    assert_eq!(o.cnt_badtask, 65535, "saturates, never wraps");
    tb.assert_lockstep();
}

#[test]
fn reset_mid_task_returns_to_reset_state() {
    let mut tb = Tb::new("reset_mid_task_returns_to_reset_state", constant(700));
    tb.reg(REG_DELAY, 9);
    tb.run(2);
    tb.task(raw_task(100.0, 100.0, 0.5, 0.0, 100, 0, 0, 0));
    tb.run(20);
    let e = tb.edge();
    tb.c.drv.push_reset(e);
    tb.step();
    let o = *tb.out(e);
    assert_eq!(o, Outputs { task_ready: 1, ..Outputs::default() }, "reset state (SPEC section 9)");
    tb.assert_lockstep();
}

#[test]
fn validated_api_rejects_what_the_hardware_must_not_see() {
    // The API side of "invalid tasks never reach the hardware": a path off the edge is rejected by name.
    let t = ScanTask::line((16000.0, 100.0), (16383.0, 100.0), 100, 1, 0, 0, 1, MODE_TRACK).unwrap();
    let mut p = BeamPlanner::new();
    assert!(p.plan(&t).is_ok());
    let c = ScanTask::new(TaskSpec {
        start: Start::Continue,
        dx: Incr::from_num(1),
        dy: Incr::ZERO,
        n: 10,
        avg: 1,
        thresh: 0,
        id: 0,
        mode: MODE_TRACK,
    })
    .unwrap();
    let e = p.plan(&c).unwrap_err().to_string();
    assert!(e.contains("axis x") && e.contains("allowed 0 ..= 16383.99993896"), "{e}");
}

// ---- RTL coverage corners (`make coverage-rtl`): values the regression streams do not produce, each with its
// ---- expectation from rtl/SPEC.md.

#[test]
fn delay_63_one_sample_lines_keep_over_64_lines_in_flight() {
    // SPEC 6/7: a line completes at f+4 with f = e+1+D, and mode-0 lines (section 4) need no result credit, so
    // with D = 63 and 1-sample continue lines popped every edge, more than 64 lines are in flight at once.
    let mut tb = Tb::new("delay_63_one_sample_lines_keep_over_64_lines_in_flight", constant(900));
    tb.reg(REG_DELAY, 63);
    tb.run(2);
    assert_eq!(tb.out(tb.edge() - 1).delay, 63, "DELAY accepted while idle");
    let mut first = raw_task(500.0, 500.0, 0.0, 0.0, 1, 0, 0, 0);
    first.mode = 0;
    tb.task(first);
    for _ in 0..149 {
        let mut t = raw_task(0.0, 0.0, 0.0, 0.0, 1, 0, 0, 0);
        t.mode = 0;
        t.cont = true;
        tb.task(t);
    }
    tb.run(400);
    let a: Vec<u64> = (0..150).map(|k| tb.accepted(k)).collect();
    // The FIFO never fills when one task is popped per edge, so the tasks are accepted on consecutive edges.
    assert_eq!(a[149] - a[20], 129, "tasks 20..149 accepted (and popped) one per edge");
    let idle = tb.first_edge(a[149], |o| o.busy == 0).expect("idle again");
    assert!(idle >= a[149] + 1 + XF_LATENCY + 63 + 4, "busy until the last line completes, D = 63 later");
    assert!(tb.outs[a[149] as usize..idle as usize].iter().all(|o| o.res_valid == 0 && o.pix_valid == 0));
    tb.assert_lockstep();
}

#[test]
fn n_14336_all_above_threshold_counts_bits_11_to_13() {
    // SPEC 6: count = N, nabove = pixels with p >= T, sv = sum(p - T), sw = sum(i * (p - T)); N = 0x3800.
    let mut tb = Tb::new("n_14336_all_above_threshold_counts_bits_11_to_13", constant(16383));
    let n: u64 = 14336;
    tb.task(raw_task(100.0, 100.0, 0.5, 0.0, n as u16, 0, 0, 1));
    tb.run(n + 40);
    tb.assert_lockstep();
    let r = tb.c.drv.log.results.first().map(|r| r.1).expect("a record");
    assert_eq!((r.count as u64, r.nabove as u64), (n, n));
    assert_eq!(r.sv as u64, n * 16382);
    assert_eq!(r.sw, 16382 * n * (n - 1) / 2);
}

#[test]
fn a_16384_full_scale_pixel_sum_reaches_bit_27() {
    // SPEC 6: the pixel sum of A = 16384 codes of 16383 is 2^28 - 2^14; p = floor(sum / A) = 16383.
    let mut tb = Tb::new("a_16384_full_scale_pixel_sum_reaches_bit_27", constant(16383));
    tb.task(raw_task(3000.0, 3000.0, 0.0, 0.0, 1, 14, 0, 0));
    tb.run(16384 + 40);
    tb.assert_lockstep();
    let r = tb.c.drv.log.results.first().map(|r| r.1).expect("a record");
    assert_eq!((r.pmin, r.pmax, r.count, r.sv), (16383, 16383, 1, 16383));
}

#[test]
fn offsets_16384_and_minus_32768_clamp_the_dac() {
    // SPEC 12: XF_OX/XF_OY take the sign extension of wdata[15:0]; XF_COMMIT copies them into the active set.
    // With the identity matrix a beam at 100 plus 16384 is above 16383 and minus 32768 below 0: both clamp.
    let mut tb = Tb::new("offsets_16384_and_minus_32768_clamp_the_dac", constant(900));
    let sample_at = |tb: &mut Tb| {
        tb.task(raw_task(100.0, 100.0, 0.0, 0.0, 1, 0, 0, 0));
        tb.run(20);
        let j = tb.accepted(tb.c.drv.log.tasks.len() - 1) + 1 + XF_LATENCY;
        dac(tb.out(j))
    };
    for (off, want) in [(0x4000u32, 16383u16), (0xFFFF_8000, 0), (0, 100)] {
        for (k, addr) in [REG_XF_OX, REG_XF_OY, REG_XF_COMMIT].into_iter().enumerate() {
            tb.reg(addr, if k == 2 { 1 } else { off });
            tb.run(1);
        }
        tb.run(2);
        assert_eq!(sample_at(&mut tb), (want, want), "offset {off:#x}");
    }
    assert_eq!(tb.out(tb.edge() - 1).cnt_cfgerr, 0, "every offset write is in range");
    tb.assert_lockstep();
}
