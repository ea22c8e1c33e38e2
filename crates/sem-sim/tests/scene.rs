//! The work-cell scene, the settable field of view and view centre, and the rendered templates.

use std::f64::consts::FRAC_PI_2;

use scan_iface::AdcSource;
use sem_sim::{law4, render_template, Distractor, SceneConfig, Sem, SemConfig, TemplateKind, ToolSpec};

fn quiet(cfg: SemConfig) -> SemConfig {
    SemConfig { shot_noise: false, amplifier_noise_lsb: 0.0, ..cfg }
}

fn workcell() -> Sem {
    Sem::new(quiet(SemConfig::workcell()), 1).unwrap()
}

/// Mean ADC level of specimen yield `y` at the tungsten preset (law (4), 12.48 primaries per sample, the
/// detector's map from yield to detected electrons per primary).
fn level(sem: &Sem, y: f64) -> f64 {
    let (s, o) = sem.config().detector.yield_map(sem.config().background_yield);
    law4::brightness_offset(sem.brightness()) + (s * y + o) * sem.primaries_per_sample() * sem.lsb_per_electron()
}

#[test]
fn default_presets_have_no_scene_and_the_old_field() {
    for cfg in [SemConfig::tungsten(), SemConfig::noisy(), SemConfig::clean()] {
        assert!(cfg.scene.is_none());
        let sem = Sem::new(cfg, 1).unwrap();
        assert_eq!(sem.field_of_view_um(), 20.0);
        assert_eq!(sem.view_centre_nm(), (0.0, 0.0));
        assert!(sem.fov_settled());
        assert_eq!(sem.tool_pose(), None);
        assert!(sem.pattern_positions_nm().is_empty());
    }
}

/// FNV-1a over the first 200 000 codes of `cfg` (seed 42) on the bench's tracking scan (x line through the ring,
/// 3 um, 12 500 samples, 40 settle, then the y line).
fn tracking_scan_fnv(cfg: SemConfig) -> u64 {
    let mut sem = Sem::new(cfg, 42).unwrap();
    let c = sem.nm_to_dac(0.0);
    let half = 1500.0 / sem.nm_per_lsb();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut n = 0;
    'outer: loop {
        for axis in 0..2 {
            for i in 0..12_540usize {
                let k = i.saturating_sub(40) as f64;
                let a = (c - half + k * 2.0 * half / 12_500.0).floor() as u16;
                let b = c.floor() as u16;
                let code = if axis == 0 { sem.sample(a, b) } else { sem.sample(b, a) };
                h = (h ^ code as u64).wrapping_mul(0x0100_0000_01b3);
                n += 1;
                if n == 200_000 {
                    break 'outer;
                }
            }
        }
    }
    h
}

#[test]
fn ideal_detector_codes_are_those_of_the_tree_before_the_scene() {
    // The figure was computed by this same loop on commit 9be6baf (before the scene, the field-of-view setter,
    // the view centre and the detector model existed; the default preset then was today's `ideal`), so any
    // change of the ideal per-sample chain, or of the generator's stream (now rand_xoshiro), fails here.
    let h = tracking_scan_fnv(SemConfig::ideal());
    assert_eq!(h, BEFORE_SCENE_FNV, "{h:#018x}");
}

/// See `ideal_detector_codes_are_those_of_the_tree_before_the_scene`.
const BEFORE_SCENE_FNV: u64 = 0xd8af_558d_b43d_997c;

#[test]
fn default_detector_codes_are_pinned() {
    // The default (cascade ET detector) changed the codes by design; this pin, computed by this loop when the
    // detector model was added, makes any later change of its per-sample chain visible (a reproducibility pin,
    // not a correctness check: the statistics are tested in tests/sem.rs and src/detector.rs).
    let h = tracking_scan_fnv(SemConfig::tungsten());
    assert_eq!(h, DEFAULT_DETECTOR_FNV, "{h:#018x}");
}

/// See `default_detector_codes_are_pinned`.
const DEFAULT_DETECTOR_FNV: u64 = 0x2012_a661_c5a2_ed7a;

#[test]
fn field_of_view_change_takes_its_settle_time() {
    let mut sem = workcell();
    assert_eq!(sem.config().fov_settle_ms, 20.0);
    let settle = (20e-3 / 40e-9) as u64; // 500 000 samples
    sem.set_field_of_view_um(20.0).unwrap();
    assert_eq!(sem.field_of_view_um(), 20.0);
    assert!((sem.nm_per_lsb() - 20_000.0 / 16384.0).abs() < 1e-12);
    assert!(!sem.fov_settled());
    assert_eq!(sem.fov_settle_remaining_samples(), settle);
    let old = 1_000_000.0 / 16384.0;
    let new = 20_000.0 / 16384.0;
    // Beam parked 4096 codes right of the centre: its stage x follows the actual field.
    let code = 8192 + 4096;
    for _ in 0..settle / 2 {
        sem.sample(code, 8192);
    }
    // Half way the remaining error is 1000^-1/2 of the step (the coil lag of 8 samples is negligible here).
    let want = 4096.0 * (new + (old - new) * 1000f64.powf(-0.5));
    let (bx, _) = sem.beam_position_nm();
    assert!((bx / want - 1.0).abs() < 2e-4, "half way: beam at {bx} nm, expected {want}");
    assert!(!sem.fov_settled());
    for _ in settle / 2..settle {
        sem.sample(code, 8192);
    }
    assert!(sem.fov_settled());
    assert_eq!(sem.actual_nm_per_lsb(), sem.nm_per_lsb());
    for _ in 0..200 {
        sem.sample(code, 8192);
    }
    let (bx, by) = sem.beam_position_nm();
    assert!((bx - 4096.0 * new).abs() < 1e-6 && by.abs() < 1e-6, "settled: beam at ({bx}, {by})");
    // A zero settle time applies at once.
    let mut fast = Sem::new(SemConfig { fov_settle_ms: 0.0, ..quiet(SemConfig::workcell()) }, 1).unwrap();
    fast.set_field_of_view_um(200.0).unwrap();
    assert!(fast.fov_settled());
}

#[test]
fn view_centre_moves_the_field_over_the_stage() {
    let mut sem = workcell();
    sem.set_field_of_view_um(20.0).unwrap();
    sem.set_view_centre_nm(100_000.0, -50_000.0).unwrap();
    assert_eq!(sem.dac_to_stage_nm(8192.0, 8192.0), (100_000.0, -50_000.0));
    let (x, y) = sem.stage_nm_to_dac(100_000.0 + 1220.703125, -50_000.0);
    assert!((x - 9192.0).abs() < 1e-9 && (y - 8192.0).abs() < 1e-9, "{x} {y}");
    for _ in 0..600_000 {
        sem.sample(8192, 8192);
    }
    assert!(sem.fov_settled());
    let (bx, by) = sem.beam_position_nm();
    assert!((bx - 100_000.0).abs() < 1e-6 && (by + 50_000.0).abs() < 1e-6, "({bx}, {by})");
}

#[test]
fn bad_field_of_view_and_view_centre_are_named_and_change_nothing() {
    let mut sem = workcell();
    for bad in [0.5, 2500.0, f64::NAN, -3.0] {
        let e = sem.set_field_of_view_um(bad).unwrap_err().to_string();
        assert!(e.contains("`field_of_view_um`") && e.contains("1 ..= 2000 um"), "{e}");
    }
    let e = sem.set_view_centre_nm(2e6, 0.0).unwrap_err().to_string();
    assert!(e.contains("`view_centre.x_nm`") && e.contains("1000000"), "{e}");
    assert_eq!(sem.field_of_view_um(), 1000.0);
    assert!(sem.fov_settled());
    let e = sem.set_tool_pose(600_000.0, 0.0, 0.0).unwrap_err().to_string();
    assert!(e.contains("`tool_pose.x_nm`") && e.contains("500000"), "{e}");
    let mut plain = Sem::new(SemConfig::tungsten(), 1).unwrap();
    assert!(plain.set_tool_pose(0.0, 0.0, 0.0).unwrap_err().to_string().contains("`scene`"));
    let bad_scene = SceneConfig { working_range_nm: 100.0, ..SceneConfig::workcell() };
    let e = Sem::new(SemConfig::tungsten().with_scene(bad_scene), 1).unwrap_err().to_string();
    assert!(e.contains("`scene.working_range_nm`"), "{e}");
    let bad_tool =
        SceneConfig { tool: ToolSpec { jaw_gap_nm: 30_000.0, ..ToolSpec::microgripper() }, ..SceneConfig::workcell() };
    let e = Sem::new(SemConfig::tungsten().with_scene(bad_tool), 1).unwrap_err().to_string();
    assert!(e.contains("`scene.tool.jaw_gap_nm`"), "{e}");
}

#[test]
fn tool_and_its_rings_are_where_documented() {
    let mut sem = workcell();
    assert_eq!(sem.tool_pose().unwrap().x_nm, 0.0);
    assert_eq!(sem.pattern_positions_nm(), vec![(35_000.0, 9_000.0), (35_000.0, -9_000.0)]);
    sem.set_tool_pose(100_000.0, 50_000.0, FRAC_PI_2).unwrap();
    let rings = sem.pattern_positions_nm();
    for (got, want) in rings.iter().zip([(91_000.0, 85_000.0), (109_000.0, 85_000.0)]) {
        assert!((got.0 - want.0).abs() < 1e-6 && (got.1 - want.1).abs() < 1e-6, "{got:?} vs {want:?}");
    }
    // Yields (the tool occludes the texture): ring column, trench, tool top around it, body, rim.
    let (rx, ry) = rings[0];
    assert!((sem.yield_at(rx, ry) - 0.45).abs() < 1e-6, "column {}", sem.yield_at(rx, ry));
    assert!((sem.yield_at(rx + 750.0, ry) - 0.08).abs() < 1e-6, "trench {}", sem.yield_at(rx + 750.0, ry));
    assert!((sem.yield_at(rx + 1500.0, ry) - 0.40).abs() < 1e-6, "top {}", sem.yield_at(rx + 1500.0, ry));
    // Body centre: 25 um behind the reference along the tool's u axis (+y here): -y.
    assert!((sem.yield_at(100_000.0, 25_000.0) - 0.40).abs() < 1e-6);
    // Body edge at u = -50 um, 0.5 um inside: the rim.
    assert!((sem.yield_at(100_000.0, 50_000.0 - 49_500.0) - 0.90).abs() < 1e-6);
    // Between the jaws (the gap) is substrate: background plus texture.
    let gap = sem.yield_at(100_000.0, 50_000.0 + 20_000.0);
    assert!((gap - 0.30).abs() <= 0.02 + 1e-9, "gap {gap}");
}

#[test]
fn particle_distractors_and_clutter_are_where_documented() {
    let sem = workcell();
    let scene = sem.scene().unwrap().clone();
    let p = sem.particle_pose().unwrap();
    assert_eq!((p.x_nm, p.y_nm, p.angle_rad), (120_000.0, 80_000.0, 0.0));
    // Particle centre: its flat top 0.45 plus the substrate texture (+-0.02).
    assert!((sem.yield_at(p.x_nm, p.y_nm) - 0.45).abs() <= 0.02 + 1e-9);
    let d = sem.distractor_positions_nm();
    assert_eq!(d, vec![(-250_000.0, 250_000.0), (300_000.0, -300_000.0)]);
    assert!(matches!(scene.distractors[0], Distractor::Ring { .. }));
    assert!((sem.yield_at(d[0].0, d[0].1) - 0.45).abs() <= 0.02 + 1e-9, "ring-like column");
    // Decoy body centre at -25 um along its u axis (angle 1 rad): the tool top yield plus texture.
    let (s, c) = 1f64.sin_cos();
    let (bx, by) = (d[1].0 - 25_000.0 * c, d[1].1 - 25_000.0 * s);
    assert!((sem.yield_at(bx, by) - 0.40).abs() <= 0.02 + 1e-9, "decoy body {}", sem.yield_at(bx, by));
    // The decoy has no lower jaw: 9 um below its axis, 30 um out, is substrate.
    let (lx, ly) = (d[1].0 + 30_000.0 * c + 9_000.0 * s, d[1].1 + 30_000.0 * s - 9_000.0 * c);
    assert!((sem.yield_at(lx, ly) - 0.30).abs() <= 0.02 + 1e-9);
    let clutter = sem.clutter_positions_nm();
    assert_eq!(clutter.len(), 60);
    assert_eq!(clutter, Sem::new(SemConfig::workcell(), 99).unwrap().clutter_positions_nm(), "seeded by the scene");
    let h = 0.5 * scene.working_range_nm;
    for &(x, y) in &clutter {
        assert!(x.abs() <= h && y.abs() <= h);
        for &(ax, ay) in d.iter().chain([(p.x_nm, p.y_nm)].iter()) {
            assert!((x - ax).hypot(y - ay) >= scene.clutter_keepout_nm);
        }
    }
}

#[test]
fn tool_occludes_what_lies_under_it() {
    let mut sem = workcell();
    let p = sem.particle_pose().unwrap();
    // Body centre (u = -25 um) over the particle.
    sem.set_tool_pose(p.x_nm + 25_000.0, p.y_nm, 0.0).unwrap();
    // (tables hold f32: 1e-6)
    assert!((sem.yield_at(p.x_nm, p.y_nm) - 0.40).abs() < 1e-6, "{}", sem.yield_at(p.x_nm, p.y_nm));
}

#[test]
fn texture_is_low_contrast_seeded_and_not_flat() {
    let a = workcell();
    let b = Sem::new(quiet(SemConfig::workcell()), 2).unwrap();
    let clutter = a.clutter_positions_nm();
    let (mut s1, mut s2, mut n) = (0.0, 0.0, 0.0);
    for i in 0..100 {
        for j in 0..100 {
            // A patch of substrate, (-400 .. -360, -100 .. -60) um, away from the tool, the particle and the
            // distractors; points within 3 um of a clutter particle (diameters <= 4 um) are left out.
            let (x, y) = (-400_000.0 + 400.0 * i as f64, -100_000.0 + 400.0 * j as f64);
            if clutter.iter().any(|&(cx, cy)| (x - cx).hypot(y - cy) < 3000.0) {
                continue;
            }
            let v = a.yield_at(x, y) - 0.30;
            assert!(v.abs() <= 0.02 + 1e-12, "({x}, {y}): {v}");
            assert_eq!(a.yield_at(x, y), b.yield_at(x, y), "the texture depends on the scene, not the SEM seed");
            s1 += v;
            s2 += v * v;
            n += 1.0;
        }
    }
    assert!(n > 9000.0, "{n} points");
    let sd = (s2 / n - (s1 / n).powi(2)).sqrt();
    assert!(sd > 0.003, "texture standard deviation {sd}");
}

#[test]
fn templates_show_the_objects_at_their_documented_levels() {
    let sem = workcell();
    // The tool at 1 um per pixel, 128 x 64: reference point at pixel (64, 32).
    let t = render_template(TemplateKind::Tool, 1000.0, 128, 64).unwrap();
    let at = |img: &sem_sim::Gray16, i: u32, j: u32| img.get_pixel(i, j).0[0] as f64;
    assert!((at(&t, 64 - 25, 32) - level(&sem, 0.40)).abs() <= 1.0, "body {}", at(&t, 39, 32));
    assert!((at(&t, 0, 0) - level(&sem, 0.30)).abs() <= 1.0, "substrate {}", at(&t, 0, 0));
    assert!((at(&t, 64 + 30, 32) - level(&sem, 0.30)).abs() <= 1.0, "jaw gap");
    assert!((at(&t, 64 + 30, 32 + 9) - level(&sem, 0.40)).abs() <= 1.0, "upper jaw");
    // Pixel straddling the body's left edge (u = -50 um: pixel 14 covers -50 .. -49 um): rim 0.90 on its whole
    // footprint.
    assert!((at(&t, 14, 32) - level(&sem, 0.90)).abs() <= 2.0, "rim {}", at(&t, 14, 32));
    // A ring on the tool top at 20 nm per pixel.
    let r = render_template(TemplateKind::ToolRing, 20.0, 160, 160).unwrap();
    assert!((at(&r, 80, 80) - level(&sem, 0.45)).abs() <= 1.0);
    assert!((at(&r, 80 + 37, 80) - level(&sem, 0.08)).abs() <= 1.0, "trench {}", at(&r, 117, 80));
    assert!((at(&r, 0, 0) - level(&sem, 0.40)).abs() <= 1.0, "tool top");
    // The particle: bright rim, darker centre, background around.
    let p = render_template(TemplateKind::Particle, 20.0, 160, 160).unwrap();
    assert!((at(&p, 80, 80) - level(&sem, 0.45)).abs() <= 2.0);
    assert!((at(&p, 0, 0) - level(&sem, 0.30)).abs() <= 1.0);
    assert!(at(&p, 80 + 48, 80) > level(&sem, 1.0), "rim {}", at(&p, 128, 80));
    // Bad input.
    assert!(render_template(TemplateKind::Tool, 0.0, 8, 8).unwrap_err().to_string().contains("`pixel_nm`"));
    assert!(render_template(TemplateKind::Tool, 10.0, 0, 8).unwrap_err().to_string().contains("`width`"));
    assert!(render_template(TemplateKind::Tool, 10.0, 8, 5000).unwrap_err().to_string().contains("`height`"));
}
