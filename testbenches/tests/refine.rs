//! The refinement unit (SPEC section 14) in lockstep: template writes, which lines are refined, the sums at every
//! candidate (computed here from the pixel stream, straight from the section's formulas), k* and its tie rule,
//! the record timing f+4+K, the A < K fallback, refused writes while busy, and that reset keeps the template.

mod common;

use common::{raw_task, Tb};
use scan_iface::*;
use scan_testbench::source::{FnSource, XorShift};

/// Pseudo-random ADC codes (seeded, every cycle a new one).
fn noisy(seed: u64) -> FnSource<impl FnMut(u64) -> u16> {
    let mut r = XorShift::new(seed);
    FnSource::new(move |_| 1000 + r.below(12000) as u16)
}

/// SPEC section 14's sums, from the pixels and the template.
fn sums(px: &[u16], tpl: &[(i16, i16)], h: i64, b: i64) -> (i8, u32, i64, i64) {
    let mut best: Option<(i64, i64, i64)> = None;
    for k in -h..=h {
        let (mut f, mut g) = (0i64, 0i64);
        for (i, &p) in px.iter().enumerate() {
            let j = i as i64 - b - k;
            if (0..256).contains(&j) {
                f += p as i64 * tpl[j as usize].0 as i64;
                g += p as i64 * tpl[j as usize].1 as i64;
            }
        }
        if best.is_none_or(|(_, bf, _)| f > bf) {
            best = Some((k, f, g));
        }
    }
    let (k, f, g) = best.unwrap();
    (k as i8, px.iter().map(|&p| p as u32).sum(), f, g)
}

fn load(tb: &mut Tb, tpl: &[(i16, i16)], h: u32, b: u32, en: bool) {
    tb.reg(REG_REF_TADDR, 0);
    tb.step();
    for &(f, g) in tpl {
        tb.reg(REG_REF_TDATA, (f as u16 as u32) | ((g as u16 as u32) << 16));
        tb.step();
    }
    tb.reg(REG_REF_CFG, en as u32 | h << 1 | b << 5);
    tb.step();
}

fn random_template(seed: u64) -> Vec<(i16, i16)> {
    let mut r = XorShift::new(seed);
    (0..256).map(|_| (r.next_u64() as i16, r.next_u64() as i16)).collect()
}

/// Run `tasks` (TRACK | IMAGE) to idle; return per line its pixels, its record and the edges of its last pixel
/// and of its record on the ports.
fn run_lines(tb: &mut Tb, tasks: &[HwTask]) -> Vec<(Vec<u16>, ResultRecord, u64, u64)> {
    for t in tasks {
        tb.task(*t);
    }
    tb.run(5);
    tb.run_until_idle(2_000_000);
    let start = tb.outs.len() - tb.c.drv.log.pixels.len().min(tb.outs.len());
    let _ = start;
    let mut out = Vec::new();
    let pixels = &tb.c.drv.log.pixels;
    let results = &tb.c.drv.log.results;
    let mut pi = 0;
    for (r_edge, rec) in results.iter() {
        let mut px = Vec::new();
        let mut last_edge = 0;
        while pi < pixels.len() {
            let (e, p) = pixels[pi];
            pi += 1;
            assert_eq!(p.id, rec.id);
            px.push(p.value);
            if p.last {
                last_edge = e;
                break;
            }
        }
        out.push((px, *rec, last_edge, *r_edge));
    }
    out
}

fn line(id: u8, n: u16, avg: u8) -> HwTask {
    let mut t = raw_task(2000.0 + id as f64, 3000.0, 0.125, 0.0625, n, avg, 3, 4000);
    t.id = id;
    t.mode = MODE_TRACK | MODE_IMAGE;
    t
}

#[test]
fn refined_sums_at_every_h_and_base_match_the_spec() {
    for (seed, h, b, n) in
        [(1u64, 0u32, 0u32, 40u16), (2, 3, 0, 256), (3, 15, 5, 300), (4, 7, 200, 260), (5, 2, 16383, 20)]
    {
        let mut tb = Tb::new("refined_sums", noisy(seed));
        let tpl = random_template(seed * 7);
        load(&mut tb, &tpl, h, b, true);
        let avg = if h >= 4 { 5 } else { 3 }; // A >= K = 2H+1
        let lines = run_lines(&mut tb, &[line(1, n, avg), line(2, n / 2 + 1, avg)]);
        assert_eq!(lines.len(), 2);
        let k = 2 * h as u64 + 1;
        for (px, rec, last_e, rec_e) in &lines {
            assert_eq!(px.len(), rec.count as usize);
            let (ks, p, f, g) = sums(px, &tpl, h as i64, b as i64);
            let want = RefineSums { ok: true, k: ks, p, f, g };
            assert_eq!(rec.refine, want, "seed {seed} h {h} b {b}");
            // Pixel pushed at f+1 (visible after f+1, popped at once), record pushed at f+4+K (FIFO empty).
            assert_eq!(*rec_e - *last_e, 3 + k, "record K edges after the CoG's f+4");
        }
        tb.assert_lockstep();
    }
}

#[test]
fn ties_take_the_smallest_candidate_and_flat_templates_give_zero() {
    // All-zero template: every F_k = 0, so k* = -H; G = 0; P still summed.
    let mut tb = Tb::new("ties", noisy(9));
    load(&mut tb, &vec![(0, 0); 256], 4, 0, true);
    let lines = run_lines(&mut tb, &[line(3, 50, 4)]);
    let (px, rec, _, _) = &lines[0];
    assert_eq!(rec.refine, RefineSums { ok: true, k: -4, p: px.iter().map(|&v| v as u32).sum(), f: 0, g: 0 });
    tb.assert_lockstep();
}

#[test]
fn short_dwell_lines_fall_back_and_keep_order() {
    // H = 3 (K = 7): A = 4 < 7 is not refined (zero fields, rok 0), A = 8 is; records in order, all K late.
    let mut tb = Tb::new("short_dwell", noisy(11));
    let tpl = random_template(5);
    load(&mut tb, &tpl, 3, 0, true);
    let lines = run_lines(&mut tb, &[line(1, 30, 3), line(2, 1, 0), line(3, 2, 2), line(4, 30, 3)]);
    let ids: Vec<u8> = lines.iter().map(|l| l.1.id).collect();
    assert_eq!(ids, [1, 2, 3, 4]);
    for (px, rec, last_e, rec_e) in &lines {
        if rec.id == 1 || rec.id == 4 {
            let (k, p, f, g) = sums(px, &tpl, 3, 0);
            assert_eq!(rec.refine, RefineSums { ok: true, k, p, f, g });
        } else {
            assert_eq!(rec.refine, RefineSums::default(), "line {} has A < K", rec.id);
        }
        assert!(*rec_e >= *last_e + 3 + 7);
    }
    tb.assert_lockstep();
}

#[test]
fn disabled_unit_changes_nothing_and_writes_are_refused_while_busy() {
    let mut tb = Tb::new("disabled", noisy(13));
    let tpl = random_template(3);
    load(&mut tb, &tpl, 2, 0, false);
    let lines = run_lines(&mut tb, &[line(1, 20, 3)]);
    let (_, rec, last_e, rec_e) = &lines[0];
    assert_eq!(rec.refine, RefineSums::default());
    assert_eq!(rec_e - last_e, 3, "EN = 0: record at f+4 as in section 6");
    // While busy: REF_CFG, REF_TADDR and REF_TDATA are refused (CFGERR each); bad fields refused when idle.
    let c0 = tb.c.outputs().cnt_cfgerr;
    tb.task(line(2, 200, 3));
    tb.run(10);
    assert_eq!(tb.c.outputs().busy, 1);
    for (a, d) in [(REG_REF_CFG, 1), (REG_REF_TADDR, 0), (REG_REF_TDATA, 5)] {
        tb.reg(a, d);
        tb.step();
    }
    assert_eq!(tb.c.outputs().cnt_cfgerr, c0 + 3);
    tb.run_until_idle(100_000);
    let c1 = tb.c.outputs().cnt_cfgerr;
    for (a, d) in [(REG_REF_CFG, 1 << 19), (REG_REF_TADDR, 256), (0xB, 0), (0xC, 0)] {
        tb.reg(a, d);
        tb.step();
    }
    assert_eq!(tb.c.outputs().cnt_cfgerr, c1 + 4);
    let n = tb.c.drv.log.results.len();
    let lines = run_lines(&mut tb, &[line(3, 20, 3)]);
    assert_eq!(lines[n].1.refine, RefineSums::default(), "the refused CFG left EN at 0");
    tb.assert_lockstep();
}

#[test]
fn reset_keeps_the_template_and_clears_the_configuration() {
    let mut tb = Tb::new("reset_keeps_template", noisy(17));
    let tpl = random_template(8);
    load(&mut tb, &tpl, 1, 0, true);
    tb.c.drv.push_reset(tb.edge());
    tb.run(3);
    // EN is 0 after reset: not refined.
    let lines = run_lines(&mut tb, &[line(1, 20, 2)]);
    assert_eq!(lines[0].1.refine, RefineSums::default());
    // Enable again without reloading: the old template is still there.
    tb.reg(REG_REF_CFG, 1 | 1 << 1);
    tb.step();
    let lines = run_lines(&mut tb, &[line(2, 20, 2)]);
    let (px, rec, _, _) = &lines[1];
    let (k, p, f, g) = sums(px, &tpl, 1, 0);
    assert_eq!(rec.refine, RefineSums { ok: true, k, p, f, g });
    tb.assert_lockstep();
}

#[test]
fn a_larger_h_written_just_after_a_line_does_not_replay_its_record() {
    // SPEC section 14: a REF_CFG write needs busy_o = 0 only. Written one edge after the last line completed,
    // with H 0 -> 15: the record and completion of that line were handed on at f+4+1 and must not come again
    // (found by the random_refinement_programs stream: the RTL tapped the spent token again at bit 2H).
    let mut tb = Tb::new("larger_h_after_line", noisy(19));
    let tpl = random_template(4);
    load(&mut tb, &tpl, 0, 0, true);
    tb.task(line(1, 10, 0));
    tb.run(5);
    tb.run_until_idle(100_000);
    tb.reg(REG_REF_CFG, 1 | 15 << 1);
    tb.step();
    tb.run(40);
    assert_eq!(tb.c.outputs().busy, 0);
    let lines = run_lines(&mut tb, &[line(2, 40, 5)]);
    assert_eq!(lines.len(), 2, "one record per line");
    let (px, rec, _, _) = &lines[1];
    let (k, p, f, g) = sums(px, &tpl, 15, 0);
    assert_eq!(rec.refine, RefineSums { ok: true, k, p, f, g });
    tb.assert_lockstep();
}
