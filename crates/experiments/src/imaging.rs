//! Raster images acquired through the scan core (paper Section III-C: the scan generator images the scene for
//! the template-matching initialisation): the firmware's [`ImagePlan`] becomes IMAGE-mode row tasks, the core
//! (RTL in lockstep with the golden model, or the golden model alone) scans them with the simulated SEM as the
//! ADC source, and the pixels popped from the pixel stream are assembled into a [`Gray16`] image.
//!
//! # Use
//! ```no_run
//! use scan_experiments::imaging::{acquire_image, AcquiredImage};
//! use scan_experiments::rig::with_core;
//! use scan_firmware::imaging::{DacRect, ImagePlan};
//! use scan_testbench::RunInfo;
//! use sem_sim::{Sem, SemConfig};
//!
//! let sem = Sem::new(SemConfig::workcell(), 1).unwrap();
//! let plan = ImagePlan::new(DacRect::full(), 256, 256, 1);
//! let info = RunInfo { name: "image".into(), seed: 1, replay: String::new() };
//! let img: AcquiredImage = with_core(sem, false, info, |c| {
//!     c.sem().set_field_of_view_um(500.0)?; // settles in SemConfig::fov_settle_ms, acquire_image waits
//!     acquire_image(c, &plan)
//! })
//! .unwrap();
//! assert_eq!(img.pixdrop, 0);
//! assert_eq!(img.mismatching_cycles, 0);
//! ```
//!
//! # Sequence (one call)
//! 1. Wait until the SEM's last magnification/view-centre change has settled ([`sem_sim::Sem::fov_settled`];
//!    [`AcquireOptions::wait_for_settle`], default on), reported as [`AcquiredImage::settle_wait_ms`].
//! 2. Wait until the core is idle (no queued or running task, both output streams empty), so that the image's
//!    tasks and the pixel stream are the image's alone. Tasks of a tracker must not be issued meanwhile.
//! 3. Rotated plans: the park task, then the nine transform writes (one per edge, commit last).
//! 4. All row tasks are queued at once (the driver feeds them as the task FIFO accepts them); pixels are taken
//!    from the pixel stream at the consumer rate [`AcquireOptions::pix_ready_per_mille`] (default 1000: ready
//!    every cycle, as the board's FX2 FIFO is; the core's 16-deep pixel FIFO then never overflows) until the
//!    last pixel of the last row has arrived or the core is idle with nothing left to pop.
//! 5. Rotated plans: the identity transform is restored (so a tracker that follows sees the identity).
//!
//! [`AcquiredImage::sim_time_ms`] is the raster time: from the cycle the row tasks are queued to the cycle the
//! last pixel is popped, at 40 ns per cycle (25 MSps); the settle wait, the idle wait and the transform writes
//! are reported separately. `motion` (in [`acquire_image_with`]) is called before every edge, as in the other
//! experiments, so a robot may move the tool while the image is taken.

use scan_firmware::imaging::{ImageError, ImagePlan, PlannedImage};
use scan_testbench::driver::RegWrite;
use sem_sim::Sem;

use crate::rig::{setting, CoreLoop, ExpError};

pub use scan_firmware::imaging::Gray16;

/// Cycle of one clock edge (ms): 40 ns.
const MS_PER_CYCLE: f64 = 40e-6;

/// How an image is taken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcquireOptions {
    /// Pixel consumer readiness (per mille per cycle), 1 ..= 1000. Default 1000.
    pub pix_ready_per_mille: u32,
    /// Wait for the SEM's magnification/view-centre change to settle first. Default true.
    pub wait_for_settle: bool,
    /// Give up (error) after this many cycles of one wait or of the raster beyond its planned length.
    /// Default 50 000 000 (2 s simulated).
    pub timeout_cycles: u64,
}

impl Default for AcquireOptions {
    fn default() -> Self {
        AcquireOptions { pix_ready_per_mille: 1000, wait_for_settle: true, timeout_cycles: 50_000_000 }
    }
}

/// One acquired image.
#[derive(Clone, Debug)]
pub struct AcquiredImage {
    /// W x H, pixel codes 0 ..= 16383 (missing pixels 0).
    pub image: Gray16,
    /// Raster time (ms simulated at 25 MSps): row tasks queued to last pixel popped.
    pub sim_time_ms: f64,
    /// Time spent waiting for the SEM to settle before the raster (ms simulated).
    pub settle_wait_ms: f64,
    /// Everything from the call to its return (ms simulated): waits, transform writes, raster, restore.
    pub total_time_ms: f64,
    /// Pixels of the plan's rows (run-in included) that never arrived.
    pub pixdrop: u64,
    /// The core's PIXDROP counter over the image (`cnt_pixdrop_o` difference; the counter saturates at 65535).
    /// Over the USB link ([`crate::usb_link`]) the counter is the newest STATUS's and may miss the last drops.
    pub hw_pixdrop: u64,
    /// Image pixels that never arrived (0 in the image).
    pub missing: u64,
    /// Lockstep cycles in which RTL and golden model differed during the call (must be 0; 0 if golden-only).
    pub mismatching_cycles: u64,
    /// Whether RTL and golden model were compared.
    pub lockstep: bool,
    /// Cycle the row tasks were queued and cycle the last pixel was popped.
    pub raster_start_cycle: u64,
    pub raster_end_cycle: u64,
    /// The plan as executed (geometry: [`PlannedImage::pixel_dac`]).
    pub planned: PlannedImage,
    /// Field of view (um) and view centre (stage nm) of the SEM during the raster.
    pub fov_um: f64,
    pub view_centre_nm: (f64, f64),
}

fn plan_error(e: ImageError) -> ExpError {
    match e {
        ImageError::Field { field, value, allowed } => ExpError::Setting { field, value, allowed },
        ImageError::Task(t) => setting("image plan", t, "a raster whose every row maps inside the DAC range"),
    }
}

/// [`acquire_image_with`] with the default options and no motion.
pub fn acquire_image(c: &mut dyn CoreLoop, plan: &ImagePlan) -> Result<AcquiredImage, ExpError> {
    acquire_image_with(c, plan, &AcquireOptions::default(), &mut |_, _| {})
}

/// Acquires the image of `plan` through the core `c` (see the module documentation for the sequence).
pub fn acquire_image_with(
    c: &mut dyn CoreLoop,
    plan: &ImagePlan,
    opts: &AcquireOptions,
    motion: &mut dyn FnMut(&mut Sem, u64),
) -> Result<AcquiredImage, ExpError> {
    if !(1..=1000).contains(&opts.pix_ready_per_mille) {
        return Err(setting("pix_ready_per_mille", opts.pix_ready_per_mille, "1 ..= 1000 per mille"));
    }
    let planned = plan.plan().map_err(plan_error)?;
    let t0 = c.cycle();
    let mism0 = c.mismatching_cycles();
    let timeout = opts.timeout_cycles;
    let step = |c: &mut dyn CoreLoop, motion: &mut dyn FnMut(&mut Sem, u64)| {
        let now = c.cycle();
        motion(c.sem(), now);
        c.step();
    };
    // 1. SEM settle.
    if opts.wait_for_settle {
        let mut n = 0u64;
        while !c.sem_ref().fov_settled() {
            if n >= timeout {
                return Err(setting("timeout_cycles", timeout, "enough cycles for the SEM to settle"));
            }
            step(c, motion);
            n += 1;
        }
    }
    let settle_wait = c.cycle() - t0;
    // 2. Core idle.
    wait_idle(c, timeout, motion)?;
    c.set_pix_ready_per_mille(opts.pix_ready_per_mille);
    let pixdrop0 = c.outputs().cnt_pixdrop;
    let mut cursor = c.pixels().len();
    let mut asm = planned.assembler();
    // 3. Park and transform.
    if let (Some(park), Some(writes)) = (planned.park, planned.transform_writes()) {
        c.push_task(park);
        wait_idle(c, timeout, motion)?;
        let now = c.cycle();
        for (addr, data) in writes {
            c.push_reg(RegWrite { at_cycle: now, addr, data });
        }
        for _ in 0..writes.len() + 1 {
            step(c, motion);
        }
    }
    // 4. Raster.
    let start = c.cycle();
    for &t in &planned.lines {
        c.push_task(t);
    }
    let limit = start + planned.raster_cycles() + timeout;
    let mut end = start;
    loop {
        while c.pixels().len() > cursor {
            let (e, p) = c.pixels()[cursor];
            cursor += 1;
            asm.push(p);
            end = e;
        }
        if asm.done() {
            break;
        }
        let o = c.outputs();
        if c.cycle() > start + 1 && c.queued_tasks() == 0 && o.busy == 0 && o.pix_valid == 0 {
            break;
        }
        if c.cycle() >= limit {
            c.set_pix_ready_per_mille(1000);
            return Err(setting("timeout_cycles", timeout, "enough cycles beyond the planned raster"));
        }
        step(c, motion);
    }
    let hw_pixdrop = c.outputs().cnt_pixdrop.wrapping_sub(pixdrop0) as u64;
    c.set_pix_ready_per_mille(1000);
    // 5. Restore the identity transform.
    if let Some(writes) = planned.restore_writes() {
        wait_idle(c, timeout, motion)?;
        let now = c.cycle();
        for (addr, data) in writes {
            c.push_reg(RegWrite { at_cycle: now, addr, data });
        }
        for _ in 0..writes.len() + 1 {
            step(c, motion);
        }
    }
    let a = asm.finish();
    let mismatching_cycles = c.mismatching_cycles() - mism0;
    let sem = c.sem_ref();
    Ok(AcquiredImage {
        image: a.image,
        sim_time_ms: (end.max(start) - start) as f64 * MS_PER_CYCLE,
        settle_wait_ms: settle_wait as f64 * MS_PER_CYCLE,
        total_time_ms: (c.cycle() - t0) as f64 * MS_PER_CYCLE,
        pixdrop: a.pixdrop,
        hw_pixdrop,
        missing: a.missing,
        mismatching_cycles,
        lockstep: c.compares(),
        raster_start_cycle: start,
        raster_end_cycle: end,
        planned,
        fov_um: sem.field_of_view_um(),
        view_centre_nm: sem.view_centre_nm(),
    })
}

/// Steps until no task is queued or running and both output streams are empty (results are popped by the
/// driver at its policy), at most `timeout` cycles.
fn wait_idle(c: &mut dyn CoreLoop, timeout: u64, motion: &mut dyn FnMut(&mut Sem, u64)) -> Result<(), ExpError> {
    for _ in 0..timeout {
        let o = c.outputs();
        if c.queued_tasks() == 0 && o.busy == 0 && o.pix_valid == 0 && o.res_valid == 0 {
            return Ok(());
        }
        let now = c.cycle();
        motion(c.sem(), now);
        c.step();
    }
    Err(setting("timeout_cycles", timeout, "enough cycles for the core to become idle"))
}
