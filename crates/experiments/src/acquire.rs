//! Automated initialisation from an unknown start (paper Section III-C), through the core: the firmware's
//! [`Acquisition`] finds the tool in a low-magnification image, zooms onto the ring through the known
//! tool-to-ring offset, refines it in a window, and hands the position to the [`Tracker`], whose priming pair and
//! first position complete the lock.
//!
//! # One run ([`run`])
//! The SEM looks at the work cell ([`SemConfig::workcell`] with the preset's beam and detector, seeded); the
//! tool's reference point is put at a random pose in the working range (uniform in x and y over
//! `start_range_nm`, angle 0, from ChaCha8 seeded with the run's seed; [`start_pose`]), or at a given one. The
//! microscope starts in the tracking view (20 um at the stage origin), i.e. the firmware knows nothing of where
//! the tool is. Then:
//! 1. [`drive`]: the acquisition's actions through the core: [`Action::SetView`] sets the SEM's field of view
//!    and view centre (it settles in `fov_settle_ms`; the firmware waits its own stated `settle_ms`),
//!    [`Action::Image`] is acquired with [`acquire_image_with`] (RTL in lockstep by default), the firmware waits
//!    out its match budget with the core idle.
//! 2. On a lock: a [`Tracker`] with the tracking view's calibration, `add_pattern` at the hand-over position;
//!    its priming pair, then its first position. That position's time is the **lock time** (from the first
//!    cycle of the acquisition), its distance to the true ring ([`Sem::pattern_positions_nm`]\[0\], in the
//!    tracking view's field frame) the **error at lock**.
//!
//! # Outcome
//! * **success**: locked and the tracker's first position within the tracking range (`tracking_range_nm`, the
//!   line scans' capture range) of the true ring;
//! * **false lock**: locked (the firmware believed it had the ring) but the hand-over position is farther than
//!   that from the true ring: on the other ring, the look-alike ring, the decoy, clutter or nothing. Reported
//!   with what was nearest ([`LockedOn`]). A failure.
//! * **not found**: the firmware gave up (every reason listed). A failure, not a false lock.
//! * **lost at priming**: locked on the ring, but the tracker lost it in its first pairs. A failure.
//!
//! # Sweeps ([`sweep`])
//! Seeds `A..B`, one run each (SEM noise and start pose from the seed); success rate, false locks, median and
//! max of lock time and error over the successful runs.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scan_firmware::acquire::{AcquireConfig, Acquisition, Action, Breakdown, Lock, MatchRecord, Mode, Outcome, View};
use scan_firmware::{Event, Tracker, TrackerConfig, CLOCK_HZ};
use scan_testbench::RunInfo;
use sem_sim::{render_template_with, Gray16, Sem, SemConfig, TemplateKind};

use crate::imaging::{acquire_image_with, AcquireOptions};
use crate::rig::{setting, with_core, CoreLoop, ExpError, Flow, Loop, Preset, RunStats};
use crate::usb_link::{with_usb_core, Board};

/// How the acquisition's tasks reach the core and its images come back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// The firmware on the core's ports (RTL in lockstep with the golden model, or the golden model alone).
    Direct,
    /// Through the host library (`scan-host`) and the FX2 packet protocol of a co-simulated board
    /// ([`crate::usb_link`]): images, and the tracker's priming after the lock.
    Usb(UsbBoard),
}

/// The board behind [`Link::Usb`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UsbBoard {
    /// The Verilated board top `xem3010_top` with board-sim's FX2 slave-FIFO model ([`scan_host::RtlBoard`]).
    Rtl,
    /// The golden core behind the Rust model of the board's host path ([`scan_host::GoldenBoard`]).
    Golden,
}

impl UsbBoard {
    pub fn name(self) -> &'static str {
        match self {
            UsbBoard::Rtl => "rtl",
            UsbBoard::Golden => "golden",
        }
    }

    /// A fresh board of this kind.
    pub fn build(self) -> Result<Board, ExpError> {
        match self {
            UsbBoard::Rtl => {
                Ok(Box::new(scan_host::RtlBoard::new().map_err(|e| setting("board", e, "a board model that builds"))?))
            }
            UsbBoard::Golden => Ok(Box::new(scan_host::GoldenBoard::new())),
        }
    }
}

/// Smallest averaging A of an image over the USB link without pixel loss: a pixel is 3 words and the board's
/// PHY moves at most one word every two cycles (rtl/board/README.md, "Throughput": lossless for A >= 8).
pub const USB_MIN_AVG: u32 = 8;

/// Largest number of view changes, images and waits one acquisition may take before the loop calls it a bug.
const MAX_ACTIONS: usize = 200;

/// Settings of the acquisition experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct AcquireSettings {
    pub preset: Preset,
    /// The SEM: the preset with the work cell ([`SemConfig::with_scene`]), field of view the tracking view's.
    pub sem: SemConfig,
    pub seed: u64,
    pub golden_only: bool,
    /// The firmware's acquisition.
    pub acq: AcquireConfig,
    pub tracker: TrackerConfig,
    /// The tool's reference point (stage nm); None: random from the seed ([`start_pose`]).
    pub start_nm: Option<(f64, f64)>,
    /// Half side of the square the random start is drawn from (nm). Default: half the working range (500 um).
    pub start_range_nm: f64,
    /// Templates (coarse, fine); None: rendered from the SEM's specimen model ([`templates_for`]).
    pub templates: Option<(Gray16, Gray16)>,
    /// Keep the images and NCC inputs for figures (the coarse image and the last window) and every image in
    /// [`Driven::images`].
    pub keep_images: bool,
    /// Direct (default) or through the host library over a co-simulated board.
    pub link: Link,
}

impl AcquireSettings {
    /// Indirect initialisation on the default work cell with `preset`'s beam and detector (the cascade `et`
    /// detector by default; [`AcquireSettings::with_detector`] for another).
    pub fn new(preset: Preset, seed: u64) -> AcquireSettings {
        let acq = AcquireConfig::indirect();
        let sem = SemConfig {
            field_of_view_nm: acq.track_fov_um * 1000.0,
            ..preset.config().with_scene(sem_sim::SceneConfig::workcell())
        };
        let half = sem.scene.as_ref().map_or(500_000.0, |s| s.half_range_nm());
        AcquireSettings {
            preset,
            sem,
            seed,
            golden_only: false,
            acq,
            tracker: TrackerConfig::default(),
            start_nm: None,
            start_range_nm: half,
            templates: None,
            keep_images: false,
            link: Link::Direct,
        }
    }

    /// The same settings with the SEM's detector `d` (contrast readjusted to keep the background level,
    /// [`SemConfig::with_detector`]); the templates, rendered from the SEM's model, follow it.
    pub fn with_detector(self, d: sem_sim::Detector) -> AcquireSettings {
        AcquireSettings { sem: self.sem.clone().with_detector(d), ..self }
    }

    pub fn validate(&self) -> Result<(), ExpError> {
        self.acq.validate().map_err(|e| ExpError::Acquire(e.into()))?;
        let Some(sc) = &self.sem.scene else {
            return Err(setting("sem.scene", "none", "a SEM with the work-cell scene"));
        };
        let half = sc.half_range_nm();
        if !(self.start_range_nm.is_finite() && self.start_range_nm >= 0.0 && self.start_range_nm <= half) {
            return Err(setting(
                "start_range_nm",
                self.start_range_nm,
                format!("0 ..= {half} nm (half the working range)"),
            ));
        }
        if let Some((x, y)) = self.start_nm {
            for (f, v) in [("start_nm.x", x), ("start_nm.y", y)] {
                if !(v.is_finite() && v.abs() <= half) {
                    return Err(setting(f, v, format!("-{half} ..= {half} nm (the working range)")));
                }
            }
        }
        Ok(())
    }
}

/// The tool's start for `seed`: uniform in +-`range_nm` in x and y (ChaCha8, value-stable across platforms).
pub fn start_pose(seed: u64, range_nm: f64) -> (f64, f64) {
    let mut r = ChaCha8Rng::seed_from_u64(seed ^ 0x5741_5254_504f_5345);
    let x = r.random_range(-1.0..=1.0) * range_nm;
    let y = r.random_range(-1.0..=1.0) * range_nm;
    (x, y)
}

/// Templates from the specimen model, each at its image's pixel size: indirect: the tool (110 x 50 um, its
/// whole outline with margin) and the tool's ring (3 um, 48 pixels at 62.5 nm: the 2 um ring and 0.5 um of the
/// tool's top around it); direct: the particle (3 um in both images).
pub fn templates_for(sem: &SemConfig, acq: &AcquireConfig) -> Result<(Gray16, Gray16), ExpError> {
    let cp = acq.coarse_pixel_nm();
    let fp = acq.window_pixel_nm;
    let px = |nm: f64, p: f64| ((nm / p).ceil() as u32).max(3);
    let r = |kind, p, w, h| render_template_with(sem, kind, p, w, h).map_err(ExpError::from);
    match acq.mode {
        Mode::Indirect { .. } => Ok((
            r(TemplateKind::Tool, cp, px(110_000.0, cp), px(50_000.0, cp))?,
            r(TemplateKind::ToolRing, fp, px(3_000.0, fp), px(3_000.0, fp))?,
        )),
        Mode::Direct => Ok((
            r(TemplateKind::Particle, cp, px(3_000.0, cp), px(3_000.0, cp))?,
            r(TemplateKind::Particle, fp, px(3_000.0, fp), px(3_000.0, fp))?,
        )),
    }
}

/// An image the acquisition took, kept for figures.
#[derive(Clone, Debug)]
pub struct KeptImage {
    pub image: Gray16,
    pub record: MatchRecord,
    /// The template it was matched with.
    pub template: Gray16,
}

/// What [`drive`] did.
#[derive(Clone, Debug)]
pub struct Driven {
    pub outcome: Outcome,
    pub breakdown: Breakdown,
    pub matches: Vec<MatchRecord>,
    /// Cycles of the acquisition from its first poll to Done (phases and the imaging's idle waits).
    pub start_cycle: u64,
    pub end_cycle: u64,
    /// Wall time of the matches on this machine (ms), against the budget charged in simulated time.
    pub matching_wall_ms: f64,
    /// Pixels the core dropped over all images (0 at the default consumer rate).
    pub pixdrop: u64,
    /// The first coarse image and the last window (if `keep`).
    pub coarse_image: Option<KeptImage>,
    pub fine_image: Option<KeptImage>,
    /// Every image in acquisition order (if `keep`).
    pub images: Vec<Gray16>,
    /// The view the microscope is in at the end.
    pub view: View,
}

/// Carry out `acq`'s actions through the core `c` until it is done; `motion` is called before every edge (the
/// robot may move, the drift may write the SEM).
pub fn drive(
    c: &mut dyn CoreLoop,
    acq: &mut Acquisition,
    keep: bool,
    motion: &mut dyn FnMut(&mut Sem, u64),
) -> Result<Driven, ExpError> {
    let start = c.cycle();
    let (mut wall, mut pixdrop) = (0.0, 0u64);
    let (mut coarse_image, mut fine_image) = (None, None);
    let mut images = Vec::new();
    let opts = AcquireOptions { wait_for_settle: false, ..AcquireOptions::default() };
    for _ in 0..MAX_ACTIONS {
        let now = c.cycle();
        match acq.poll(now) {
            Some(Action::Done(outcome)) => {
                return Ok(Driven {
                    outcome,
                    breakdown: *acq.breakdown(),
                    matches: acq.matches().to_vec(),
                    start_cycle: start,
                    end_cycle: now,
                    matching_wall_ms: wall,
                    pixdrop,
                    coarse_image,
                    fine_image,
                    images,
                    view: acq.view(),
                })
            }
            Some(Action::SetView(v)) => {
                let sem = c.sem();
                sem.set_field_of_view_um(v.fov_um)?;
                sem.set_view_centre_nm(v.centre_nm.0, v.centre_nm.1)?;
            }
            Some(Action::Image(req)) => {
                let img = acquire_image_with(c, &req.plan, &opts, motion)?;
                pixdrop += img.pixdrop;
                let t = Instant::now();
                acq.on_image(c.cycle(), &img.image)?;
                wall += t.elapsed().as_secs_f64() * 1e3;
                if keep {
                    images.push(img.image.clone());
                    let record = acq.matches().last().expect("on_image records its match").clone();
                    let (ct, ft) = acq.templates();
                    let k =
                        |template: &Gray16| KeptImage { image: img.image.clone(), record, template: template.clone() };
                    match req.stage {
                        scan_firmware::acquire::Stage::Coarse if coarse_image.is_none() => coarse_image = Some(k(ct)),
                        scan_firmware::acquire::Stage::Coarse => {}
                        scan_firmware::acquire::Stage::Fine => fine_image = Some(k(ft)),
                    }
                }
            }
            None => {
                let until =
                    acq.next_due().ok_or_else(|| setting("acquisition", "waiting for nothing", "a due time"))?;
                while c.cycle() < until {
                    let now = c.cycle();
                    motion(c.sem(), now);
                    c.step();
                }
            }
        }
    }
    Err(setting("acquisition", format!("more than {MAX_ACTIONS} actions"), "an outcome within that"))
}

/// What the nearest object to a lock was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LockedOn {
    /// The ring the acquisition looks for (the tool's first).
    Target,
    /// Another ring on the tool.
    OtherRing,
    /// A look-alike distractor.
    Distractor,
    /// The 2 um particle.
    Particle,
    /// A clutter particle.
    Clutter,
    /// Nothing within 3 um.
    Nothing,
}

impl LockedOn {
    pub fn name(self) -> &'static str {
        match self {
            LockedOn::Target => "target",
            LockedOn::OtherRing => "other ring",
            LockedOn::Distractor => "distractor",
            LockedOn::Particle => "particle",
            LockedOn::Clutter => "clutter",
            LockedOn::Nothing => "nothing",
        }
    }
}

/// Classify a stage position against the scene's truth.
pub fn locked_on(sem: &Sem, p: (f64, f64), capture_nm: f64) -> (LockedOn, f64) {
    let d = |q: (f64, f64)| (p.0 - q.0).hypot(p.1 - q.1);
    let rings = sem.pattern_positions_nm();
    let target = rings.first().map_or(f64::INFINITY, |&q| d(q));
    if target <= capture_nm {
        return (LockedOn::Target, target);
    }
    let mut best = (LockedOn::Nothing, 3000.0);
    let mut consider = |k: LockedOn, q: (f64, f64)| {
        if d(q) < best.1 {
            best = (k, d(q));
        }
    };
    for &q in rings.iter().skip(1) {
        consider(LockedOn::OtherRing, q);
    }
    for q in sem.distractor_positions_nm() {
        consider(LockedOn::Distractor, q);
    }
    if let Some(pp) = sem.particle_pose() {
        consider(LockedOn::Particle, (pp.x_nm, pp.y_nm));
    }
    for q in sem.clutter_positions_nm() {
        consider(LockedOn::Clutter, q);
    }
    (best.0, target)
}

/// The tracker's first measuring pair: (available cycle, position) or why it was lost.
type FirstPair = Result<(u64, (f64, f64)), String>;

/// Simulated time per phase (ms).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LockTimes {
    pub imaging_ms: f64,
    pub matching_ms: f64,
    pub zoom_ms: f64,
    /// Hand-over to the tracker's first position: priming pair and first measuring pair.
    pub priming_ms: f64,
    /// The rest: the imaging's waits for an idle core and its pipeline (the acquisition's total minus its
    /// phases).
    pub other_ms: f64,
    pub total_ms: f64,
}

/// One run.
#[derive(Clone, Debug)]
pub struct AcquireRun {
    pub seed: u64,
    /// The tool's reference point (stage nm) and the true target ring.
    pub start_nm: (f64, f64),
    pub truth_nm: (f64, f64),
    pub success: bool,
    pub false_lock: bool,
    /// What the hand-over position was nearest to, and its distance from the target ring (nm).
    pub locked_on: Option<LockedOn>,
    pub handover_error_nm: Option<f64>,
    /// The tracker's first position minus the truth (field frame, nm).
    pub lock_error_nm: Option<f64>,
    pub lock_time_ms: Option<f64>,
    pub times: LockTimes,
    /// Not found / lost at priming: why.
    pub failure: Option<String>,
    pub lock: Option<Lock>,
    pub driven: Driven,
    /// The tracker's first position (field frame) and its thresholds after priming.
    pub first_position_nm: Option<(f64, f64)>,
    pub thresholds: Option<[u16; 2]>,
    pub stats: RunStats,
}

fn ms(cycles: u64) -> f64 {
    cycles as f64 / CLOCK_HZ * 1e3
}

/// One acquisition from an unknown start.
pub fn run(s: &AcquireSettings) -> Result<AcquireRun, ExpError> {
    s.validate()?;
    let start = s.start_nm.unwrap_or_else(|| start_pose(s.seed, s.start_range_nm));
    let mut sem = Sem::new(s.sem.clone(), s.seed)?;
    sem.set_tool_pose(start.0, start.1, 0.0)?;
    let (ct, ft) = match &s.templates {
        Some(t) => t.clone(),
        None => templates_for(&s.sem, &s.acq)?,
    };
    let current = View { fov_um: sem.field_of_view_um(), centre_nm: sem.view_centre_nm() };
    let info = RunInfo {
        name: "acquire".into(),
        seed: s.seed,
        replay: format!("cargo run --release -p scangen -- acquire --seed {}", s.seed),
    };
    let lag = sem.total_lag_samples();
    let golden = s.golden_only;
    let body = |c: &mut dyn CoreLoop| {
        let t0 = std::time::Instant::now();
        let mut acq = Acquisition::new(s.acq.clone(), ct, ft, current)?;
        // Progress in simulated ms; the length of an acquisition is not known in advance (total 0).
        let c0 = c.cycle();
        crate::progress::begin("acquisition (simulated ms)", 0);
        let d = drive(c, &mut acq, s.keep_images, &mut |_, now| {
            if (now - c0).is_multiple_of(25_000) {
                crate::progress::advance((now - c0) / 25_000);
            }
        })?;
        let truth_stage = c.sem_ref().pattern_positions_nm()[0];
        let b = d.breakdown;
        let mut times = LockTimes {
            imaging_ms: ms(b.imaging_cycles),
            matching_ms: ms(b.matching_cycles),
            zoom_ms: ms(b.zoom_cycles),
            ..LockTimes::default()
        };
        let mut r = AcquireRun {
            seed: s.seed,
            start_nm: start,
            truth_nm: truth_stage,
            success: false,
            false_lock: false,
            locked_on: None,
            handover_error_nm: None,
            lock_error_nm: None,
            lock_time_ms: None,
            times,
            failure: None,
            lock: None,
            driven: d.clone(),
            first_position_nm: None,
            thresholds: None,
            stats: RunStats::default(),
        };
        match &d.outcome {
            Outcome::NotFound { reasons } => r.failure = Some(reasons.join("; ")),
            Outcome::Locked(lock) => {
                let (on, dist) = locked_on(c.sem_ref(), lock.stage_nm, s.tracker.tracking_range_nm);
                r.locked_on = Some(on);
                r.handover_error_nm = Some(dist);
                r.false_lock = on != LockedOn::Target;
                r.lock = Some((**lock).clone());
                if !r.false_lock {
                    let cal = lock.view.calibration()?;
                    let tcfg = TrackerConfig { alpha: s.acq.tracker_alpha, ..s.tracker.clone() };
                    let mut fw = Tracker::new(tcfg, cal, lag)?;
                    let p = fw.add_pattern(nalgebra::Point2::new(lock.field_nm.0, lock.field_nm.1))?;
                    let mut lp = Loop::new(fw, c);
                    let handover = c.cycle();
                    let mut got: Option<FirstPair> = None;
                    let mut thr = None;
                    let limit = handover + 10 * s.tracker.update_period_cycles;
                    lp.run(c, limit, &mut |_, _| {}, &mut |_fw, ev, _| match ev {
                        Event::Primed { thresholds, .. } => {
                            thr = Some(thresholds);
                            Flow::Continue
                        }
                        Event::Position(u) => {
                            got = Some(Ok((u.available_cycle, (u.position_nm.x, u.position_nm.y))));
                            Flow::Stop
                        }
                        Event::Lost { reason, .. } => {
                            got = Some(Err(reason.to_string()));
                            Flow::Stop
                        }
                    })?;
                    let _ = p;
                    r.thresholds = thr;
                    match got {
                        Some(Ok((at, pos))) => {
                            let tf = lock.view.stage_to_field(truth_stage);
                            let e = (pos.0 - tf.0).hypot(pos.1 - tf.1);
                            r.first_position_nm = Some(pos);
                            r.lock_error_nm = Some(e);
                            times.priming_ms = ms(at - handover);
                            times.total_ms = ms(at - d.start_cycle);
                            times.other_ms = ms(handover - d.start_cycle) - ms(b.total_cycles());
                            r.lock_time_ms = Some(times.total_ms);
                            r.success = e <= s.tracker.tracking_range_nm;
                            if !r.success {
                                r.failure = Some(format!("first tracked position {e:.0} nm from the ring"));
                            }
                        }
                        Some(Err(why)) => r.failure = Some(format!("lost at priming: {why}")),
                        None => r.failure = Some("no tracked position within 10 update periods".into()),
                    }
                    r.times = times;
                } else {
                    r.failure = Some(format!("false lock on {} ({dist:.0} nm from the ring)", on.name()));
                }
            }
        }
        let wall = t0.elapsed().as_secs_f64();
        let report = c.finish();
        r.stats.add(&*c, wall, &report);
        Ok(r)
    };
    match s.link {
        Link::Direct => with_core(sem, golden, info, body),
        Link::Usb(board) => with_usb_core(board.build()?, sem, info, body),
    }
}

/// Median and max.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MedMax {
    pub median: f64,
    pub max: f64,
    pub n: usize,
}

impl MedMax {
    pub fn of(v: &[f64]) -> MedMax {
        if v.is_empty() {
            return MedMax { median: f64::NAN, max: f64::NAN, n: 0 };
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len();
        let median = if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) };
        MedMax { median, max: s[n - 1], n }
    }
}

/// A sweep over seeds.
#[derive(Clone, Debug)]
pub struct AcquireSweep {
    pub seeds: (u64, u64),
    pub runs: Vec<AcquireRun>,
    pub success_rate: f64,
    pub false_locks: usize,
    pub not_found: usize,
    pub lock_time_ms: MedMax,
    pub lock_error_nm: MedMax,
    /// Per phase, over the successful runs.
    pub imaging_ms: MedMax,
    pub matching_ms: MedMax,
    pub zoom_ms: MedMax,
    pub priming_ms: MedMax,
    pub matching_wall_ms: MedMax,
    pub stats: RunStats,
}

/// Runs seeds `a..b` (each its own SEM noise and start), calling `progress(done, total)` after each.
pub fn sweep(
    base: &AcquireSettings,
    a: u64,
    b: u64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<AcquireSweep, ExpError> {
    if b <= a || b - a > 100_000 {
        return Err(setting("seeds", format!("{a}..{b}"), "A..B with A < B, at most 100000 seeds"));
    }
    let mut runs = Vec::with_capacity((b - a) as usize);
    let mut stats = RunStats::default();
    for (k, seed) in (a..b).enumerate() {
        let s = AcquireSettings { seed, start_nm: None, ..base.clone() };
        let r = run(&s)?;
        stats.runs += r.stats.runs;
        stats.lockstep = r.stats.lockstep;
        stats.cycles += r.stats.cycles;
        stats.wall_s += r.stats.wall_s;
        stats.mismatching_cycles += r.stats.mismatching_cycles;
        if stats.first_mismatch.is_none() {
            stats.first_mismatch = r.stats.first_mismatch.clone();
        }
        stats.clipped_samples += r.stats.clipped_samples;
        runs.push(r);
        progress(k + 1, (b - a) as usize);
    }
    stats.cycles_per_s = if stats.wall_s > 0.0 { stats.cycles as f64 / stats.wall_s } else { 0.0 };
    let ok: Vec<&AcquireRun> = runs.iter().filter(|r| r.success).collect();
    let col = |f: &dyn Fn(&AcquireRun) -> f64| MedMax::of(&ok.iter().map(|r| f(r)).collect::<Vec<_>>());
    Ok(AcquireSweep {
        seeds: (a, b),
        success_rate: ok.len() as f64 / runs.len() as f64,
        false_locks: runs.iter().filter(|r| r.false_lock).count(),
        not_found: runs.iter().filter(|r| matches!(r.driven.outcome, Outcome::NotFound { .. })).count(),
        lock_time_ms: col(&|r| r.lock_time_ms.unwrap_or(f64::NAN)),
        lock_error_nm: col(&|r| r.lock_error_nm.unwrap_or(f64::NAN)),
        imaging_ms: col(&|r| r.times.imaging_ms),
        matching_ms: col(&|r| r.times.matching_ms),
        zoom_ms: col(&|r| r.times.zoom_ms),
        priming_ms: col(&|r| r.times.priming_ms),
        matching_wall_ms: MedMax::of(&runs.iter().map(|r| r.driven.matching_wall_ms).collect::<Vec<_>>()),
        runs,
        stats,
    })
}
