//! Images acquired through the core (RTL in lockstep with the golden model) checked pixel by pixel against the
//! simulated SEM's noise-free signal.
//!
//! # The bound (derived from the SEM's documented model, `sem_sim` crate docs)
//! With shot and amplifier noise off, the ADC code paired with the sample shown after edge e (beam delay D) is
//! round(s_n), n = e + D, where s_n = sum_m h_m S(b_{n-m}) is the detector low-pass (weights h_m >= 0 summing
//! to one) of the noise-free signal S at the beam positions b, and b_t = sum_j g_j x_{t-j} is the coil low-pass
//! of the DAC positions x (weights g_j >= 0 summing to one). So s_n is a convex combination of S over beam
//! positions, each a convex combination of DAC positions: truncating the detector at m <= 20 samples (weight
//! left e^(-20 * 40/80) = 4.5e-5, times the signal range < 16384: < 0.75 LSB) and the coil at j <= 56 samples
//! (weight left (1 - a)^56, a = 1 - e^(-40/320): 9.1e-4), the beam lies within the hull of the DAC positions of
//! samples e + D - 76 ..= e + D, widened by 9.1e-4 times the farthest earlier position of the row (the row's
//! span; earlier rows are more than settle + run-in = 112 samples back: e^(-112/8) * 16384 < 0.02 codes, added).
//! Along a row (fixed y, unrotated) the hull is a segment, and S on it is sampled at 1/4 code; rotated rows are
//! widened by 1.5 codes across (the floor of the transformed codes). The pixel, floor of the mean of A rounded
//! codes, then lies in [min S - 1.5 - 0.75, max S + 0.5 + 0.75]. Where the row ends at the DAC range's edge
//! without run-out (a sample e + D past the row's end), the pixel is not checked (documented flyback).

use scan_experiments::imaging::{acquire_image, acquire_image_with, AcquireOptions, AcquiredImage};
use scan_experiments::rig::{with_core, ExpError};
use scan_firmware::imaging::{DacRect, ImagePlan, ROI_MAX};
use scan_testbench::RunInfo;
use sem_sim::{Sem, SemConfig};

fn info(name: &str) -> RunInfo {
    RunInfo { name: name.into(), seed: 1, replay: format!("cargo test -p scan-experiments --test imaging {name}") }
}

/// The work cell without noise, settling at once, field of view `fov_um` centred on `centre` (stage nm).
fn sem_at(fov_um: f64, centre: (f64, f64)) -> Sem {
    let cfg = SemConfig { shot_noise: false, amplifier_noise_lsb: 0.0, fov_settle_ms: 0.0, ..SemConfig::workcell() };
    let mut sem = Sem::new(cfg, 1).unwrap();
    sem.set_field_of_view_um(fov_um).unwrap();
    sem.set_view_centre_nm(centre.0, centre.1).unwrap();
    sem
}

fn acquire(sem: Sem, plan: &ImagePlan, golden_only: bool) -> (AcquiredImage, Sem) {
    with_core(sem, golden_only, info("imaging"), |c| {
        let img = acquire_image(c, plan)?;
        Ok((img, c.sem_ref().clone()))
    })
    .unwrap()
}

struct Check {
    checked: usize,
    skipped: usize,
    flat: usize,
    worst_excess: f64,
}

/// Every pixel against the bound of the module documentation.
fn check_pixels(sem: &Sem, img: &AcquiredImage) -> Check {
    let p = &img.planned;
    let d = sem.total_lag_samples() as i64;
    let a = p.plan.avg as i64;
    let m = p.pixels_per_line() as i64 * a;
    let coil_a = 1.0 - (-40.0f64 / 320.0).exp();
    let tail = (1.0 - coil_a).powi(56);
    let rotated = p.rotated();
    let s_at = |x: f64, y: f64| sem.expected_signal_at_dac(x, y);
    let mut c = Check { checked: 0, skipped: 0, flat: 0, worst_excess: 0.0 };
    for j in 0..p.plan.height {
        let span = {
            let (a0, _) = p.sample_dac(j, 0);
            let (a1, _) = p.sample_dac(j, (m - 1) as u64);
            (a1 as f64 - a0 as f64).abs() + 1.0
        };
        let widen = tail * span + 0.02;
        for i in 0..p.plan.width {
            let k0 = (p.preroll_pixels as i64 + i as i64) * a;
            if k0 + a - 1 + d > m - 1 {
                c.skipped += 1;
                continue;
            }
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            let first = (k0 + d - 76).max(0);
            let last = k0 + a - 1 + d;
            let (x0, y0) = p.sample_dac(j, first as u64);
            let (x1, y1) = p.sample_dac(j, last as u64);
            let (x0, y0, x1, y1) = (x0 as f64, y0 as f64, x1 as f64, y1 as f64);
            let len = (x1 - x0).hypot(y1 - y0);
            let (ux, uy) = if len > 0.0 { ((x1 - x0) / len, (y1 - y0) / len) } else { (1.0, 0.0) };
            let steps = ((len + 2.0 * widen) * 4.0).ceil() as usize + 1;
            let across: &[f64] = if rotated { &[-1.5, 0.0, 1.5] } else { &[0.0] };
            for &w in across {
                for t in 0..=steps {
                    let s = -widen + t as f64 * (len + 2.0 * widen) / steps as f64;
                    let v = s_at(x0 + s * ux - w * uy, y0 + s * uy + w * ux);
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            let got = img.image.get_pixel(i, j).0[0] as f64;
            let (min_ok, max_ok) = (lo - 1.5 - 0.75, hi + 0.5 + 0.75);
            let excess = (min_ok - got).max(got - max_ok);
            c.worst_excess = c.worst_excess.max(excess);
            assert!(
                got >= min_ok && got <= max_ok,
                "pixel ({i}, {j}) = {got}, noise-free signal over its window {lo:.2} ..= {hi:.2} (A = {a}, plan {:?})",
                p.plan
            );
            if hi - lo < 1.0 {
                c.flat += 1;
            }
            c.checked += 1;
        }
    }
    c
}

#[test]
fn lockstep_image_matches_the_sem_model_for_several_averagings() {
    // The tool's first ring at 20 um field of view: 256 x 16 pixels over 8 x 1.2 um about its centre (pitch
    // 25.6 codes = 31 nm across, 75 codes down), tool top on both sides of the ring.
    let probe = sem_at(1000.0, (0.0, 0.0));
    let ring = probe.pattern_positions_nm()[0];
    for avg in [1, 2, 4] {
        let sem = sem_at(20.0, ring);
        let (cx, cy) = sem.stage_nm_to_dac(ring.0, ring.1);
        let plan = ImagePlan::new(DacRect::centred(cx, cy, 6553.6, 1200.0), 256, 16, avg);
        let (img, sem) = acquire(sem, &plan, false);
        assert!(img.lockstep);
        assert_eq!(img.mismatching_cycles, 0);
        assert_eq!(img.pixdrop, 0);
        assert_eq!(img.hw_pixdrop, 0);
        assert_eq!(img.missing, 0);
        let c = check_pixels(&sem, &img);
        assert_eq!(c.checked, 256 * 16, "A = {avg}: every pixel has its run-out");
        assert!(c.flat > 1000, "A = {avg}: only {} flat pixels", c.flat);
        // The lag is compensated by D: both low-passes are linear with unit gain, so the x centroid of the image
        // above the tool-top level equals the centroid of the noise-free signal shifted by (L - D) d, where
        // L = 9.052 samples is the model's coil plus detector lag, D = 9 the register, d = pitch / A the
        // sample step (codes): the pixel paired with DAC position x saw the beam at x + (D - L) d. Rows hold the
        // ring with 3 um of flat tool top on either side (12 coil time constants at A = 1), so nothing of the
        // smoothed signal is cut off. Tolerance 0.15 d (quantisation of the pixels and of the integral); a D
        // one sample off would be 1 d away.
        let p = &img.planned;
        let d = p.plan.pitch().0 / avg as f64;
        let lag = sem.coil_lag_samples_exact() + sem.detector_lag_samples_exact();
        let bg = sem.expected_signal_at(ring.0 + 3500.0, ring.1);
        let (mut meas_w, mut meas_m, mut model_w, mut model_m) = (0.0, 0.0, 0.0, 0.0);
        for j in 0..16 {
            for i in 0..256 {
                let (x, _) = p.pixel_dac(i, j);
                let v = img.image.get_pixel(i, j).0[0] as f64 - bg;
                meas_w += x * v;
                meas_m += v;
            }
            let (xa, y) = p.pixel_dac(0, j);
            let (xb, _) = p.pixel_dac(255, j);
            let n = ((xb - xa) * 4.0) as usize;
            let mut row_m = 0.0;
            let mut row_w = 0.0;
            for k in 0..=n {
                let x = xa + k as f64 * 0.25;
                let v = sem.expected_signal_at_dac(x, y) - bg;
                row_w += x * v;
                row_m += v;
            }
            // Each row weighs in with its mass per pixel, as in the image sum.
            let per_pixel = row_m * 0.25 / p.plan.pitch().0;
            model_w += row_w / row_m * per_pixel;
            model_m += per_pixel;
        }
        let shift = (meas_w / meas_m - model_w / model_m) / d;
        let want = lag - sem.total_lag_samples() as f64;
        assert!(
            (shift - want).abs() <= 0.15,
            "A = {avg}: image centroid {shift:.3} samples from the model's, expected {want:.3}"
        );
        // Raster time: H (settle + (P + W + Q) A) cycles, plus the pipeline (XF latency 3, D, pixel FIFO, pop).
        let raster = img.planned.raster_cycles() as f64 * 40e-6;
        assert!(
            img.sim_time_ms >= raster && img.sim_time_ms <= raster + 30.0 * 40e-6,
            "{} vs {raster}",
            img.sim_time_ms
        );
    }
}

#[test]
fn roi_in_the_corners_of_the_dac_range() {
    // Low magnification (1 mm): the corners of the field are bare substrate with texture and clutter.
    for (x0, y0) in [(0.0, 0.0), (ROI_MAX - 256.0, 0.0), (0.0, ROI_MAX - 256.0), (ROI_MAX - 256.0, ROI_MAX - 256.0)] {
        let sem = sem_at(1000.0, (0.0, 0.0));
        let plan = ImagePlan::new(DacRect::new(x0, y0, x0 + 256.0, y0 + 256.0), 32, 32, 4);
        let (img, sem) = acquire(sem, &plan, false);
        assert_eq!(img.mismatching_cycles, 0);
        assert_eq!(img.pixdrop, 0);
        let c = check_pixels(&sem, &img);
        // At the right edge there is no run-out: the last ceil(D / A) = 3 columns are not checked.
        let want_skipped = if x0 > 0.0 { 32 * 3 } else { 0 };
        assert_eq!(c.skipped, want_skipped, "({x0}, {y0})");
        assert_eq!(c.checked + c.skipped, 32 * 32);
    }
}

#[test]
fn rotated_image_shows_the_ring_turned_about_the_roi_centre() {
    let probe = sem_at(1000.0, (0.0, 0.0));
    let ring = probe.pattern_positions_nm()[0];
    let sem = sem_at(20.0, ring);
    let (cx, cy) = sem.stage_nm_to_dac(ring.0, ring.1);
    // 2.6 um square about the ring, rotated by 0.7 rad; the ring is round, so the image is the same ring, and
    // every pixel must still fit the model at the position the transform put it.
    let plan =
        ImagePlan { rotation_rad: Some(0.7), ..ImagePlan::new(DacRect::centred(cx, cy, 2048.0, 2048.0), 64, 64, 4) };
    let (img, sem) = acquire(sem, &plan, false);
    assert_eq!(img.mismatching_cycles, 0);
    assert_eq!(img.pixdrop, 0);
    let c = check_pixels(&sem, &img);
    assert_eq!(c.checked, 64 * 64);
    // A pixel at the rotated raster's corner lies where the rotation put it (not where the unrotated one would).
    let (px, py) = img.planned.pixel_dac(0, 0);
    let (s, co) = 0.7f64.sin_cos();
    let (ux, uy) = (-1024.0, -1024.0);
    assert!((px - (cx + co * ux - s * uy)).abs() < 40.0 && (py - (cy + s * ux + co * uy)).abs() < 40.0);
    // The identity is back after the image.
    let (img2, _) = with_core(sem_at(20.0, ring), false, info("rotate-twice"), |core| {
        acquire_image(core, &plan)?;
        let plain = ImagePlan::new(DacRect::centred(cx, cy, 640.0, 640.0), 16, 16, 1);
        Ok((acquire_image(core, &plain)?, ()))
    })
    .unwrap();
    assert!(!img2.planned.rotated());
    assert_eq!(img2.mismatching_cycles, 0);
}

#[test]
fn pixdrop_is_zero_at_the_default_rate_and_counted_with_a_slow_consumer() {
    let plan = ImagePlan::new(DacRect::new(4000.0, 4000.0, 4512.0, 4064.0), 64, 8, 1);
    let (fast, _) = acquire(sem_at(1000.0, (0.0, 0.0)), &plan, false);
    assert_eq!((fast.pixdrop, fast.hw_pixdrop, fast.missing), (0, 0, 0));
    let slow = with_core(sem_at(1000.0, (0.0, 0.0)), false, info("slow-consumer"), |c| {
        let opts = AcquireOptions { pix_ready_per_mille: 300, ..AcquireOptions::default() };
        acquire_image_with(c, &plan, &opts, &mut |_, _| {})
    })
    .unwrap();
    assert_eq!(slow.mismatching_cycles, 0);
    // A = 1: one pixel per cycle into a 16-deep FIFO drained 30 % of the cycles: most pixels are dropped, and
    // the assembler's count equals the core's counter.
    assert!(slow.pixdrop > 100, "pixdrop {}", slow.pixdrop);
    assert_eq!(slow.pixdrop, slow.hw_pixdrop);
    assert!(slow.missing > 0 && slow.missing <= slow.pixdrop);
}

#[test]
fn the_sem_settle_time_is_waited_for_and_reported() {
    let cfg = SemConfig { shot_noise: false, amplifier_noise_lsb: 0.0, fov_settle_ms: 2.0, ..SemConfig::workcell() };
    let mut sem = Sem::new(cfg, 1).unwrap();
    sem.set_field_of_view_um(200.0).unwrap();
    let plan = ImagePlan::new(DacRect::new(8000.0, 8000.0, 8064.0, 8016.0), 16, 4, 1);
    let (img, sem) = acquire(sem, &plan, true);
    assert!(sem.fov_settled());
    // 2 ms = 50 000 cycles after the change, minus the cycles with_core spent programming DELAY (4).
    assert!((img.settle_wait_ms - 2.0).abs() <= 5.0 * 40e-6, "{}", img.settle_wait_ms);
    assert!(img.total_time_ms > img.settle_wait_ms + img.sim_time_ms);
}

#[test]
fn bad_plans_are_refused_before_anything_reaches_the_core() {
    let sem = sem_at(1000.0, (0.0, 0.0));
    let r = with_core(sem, true, info("bad"), |c| {
        let before = c.cycle();
        let mut errs = Vec::new();
        for plan in [
            ImagePlan::new(DacRect::full(), 0, 8, 1),
            ImagePlan::new(DacRect::full(), 8, 8, 3),
            ImagePlan::new(DacRect::new(0.0, 0.0, 17000.0, 10.0), 8, 8, 1),
            ImagePlan { rotation_rad: Some(0.5), ..ImagePlan::new(DacRect::full(), 8, 8, 1) },
        ] {
            errs.push(acquire_image(c, &plan).unwrap_err());
        }
        assert_eq!(c.cycle(), before, "nothing ran");
        Ok(errs)
    })
    .unwrap();
    let msg: Vec<String> = r.iter().map(|e: &ExpError| e.to_string()).collect();
    assert!(msg[0].contains("`width` = 0") && msg[0].contains("1 ..= 16384"), "{}", msg[0]);
    assert!(msg[1].contains("`avg` = 3"), "{}", msg[1]);
    assert!(msg[2].contains("`roi.x1` = 17000"), "{}", msg[2]);
    assert!(msg[3].contains("beam transform"), "{}", msg[3]);
}
