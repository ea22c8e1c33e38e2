//! Images through the USB host path (host library, FX2 packet protocol, the Verilated board top) against the
//! direct path, on the noise-free work cell: with shot and amplifier noise off the SEM is a deterministic
//! function of the DAC trajectory, so the two images differ only where the rows' start times differ enough to
//! matter (the beam's low-pass history more than settle + run-in back: below 0.02 codes, see tests/imaging.rs).

use scan_experiments::acquire::{UsbBoard, USB_MIN_AVG};
use scan_experiments::imaging::{acquire_image, AcquiredImage};
use scan_experiments::rig::with_core;
use scan_experiments::usb_link::{with_usb_core, UsbCore};
use scan_firmware::imaging::{DacRect, ImagePlan};
use scan_testbench::RunInfo;
use sem_sim::{Sem, SemConfig};

fn info() -> RunInfo {
    RunInfo { name: "usb_link".into(), seed: 1, replay: "cargo test -p scan-experiments --test usb_link".into() }
}

fn sem() -> Sem {
    let cfg = SemConfig { shot_noise: false, amplifier_noise_lsb: 0.0, fov_settle_ms: 0.0, ..SemConfig::workcell() };
    let mut sem = Sem::new(cfg, 1).unwrap();
    sem.set_field_of_view_um(300.0).unwrap();
    sem
}

fn direct(plan: &ImagePlan) -> AcquiredImage {
    with_core(sem(), false, info(), |c| acquire_image(c, plan)).unwrap()
}

fn usb(plan: &ImagePlan, board: UsbBoard) -> AcquiredImage {
    with_usb_core(board.build().unwrap(), sem(), info(), |c| acquire_image(c, plan)).unwrap()
}

fn differing(a: &AcquiredImage, b: &AcquiredImage) -> usize {
    a.image.as_raw().iter().zip(b.image.as_raw()).filter(|(x, y)| x != y).count()
}

#[test]
fn image_through_the_board_top_equals_the_direct_image() {
    let plan = ImagePlan::new(DacRect::new(4000.0, 4000.0, 12000.0, 12000.0), 48, 40, USB_MIN_AVG);
    let d = direct(&plan);
    let u = usb(&plan, UsbBoard::Rtl);
    assert_eq!((d.pixdrop, d.missing, d.mismatching_cycles), (0, 0, 0));
    assert_eq!((u.pixdrop, u.missing), (0, 0));
    // The scene has structure (a blank image would make the comparison empty).
    let v = d.image.as_raw();
    assert!(v.iter().max().unwrap() - v.iter().min().unwrap() > 1000);
    assert_eq!(differing(&u, &d), 0);
    // The link costs time: results and pixels arrive after the PHY, the FX2 and its packet commit.
    assert!(u.raster_end_cycle - u.raster_start_cycle > d.raster_end_cycle - d.raster_start_cycle);
}

#[test]
fn image_below_the_link_rate_loses_counted_pixels() {
    // A = 2: a pixel every 2 cycles needs 1.5 words per cycle; the link moves 0.5: PIXDROP, counted.
    let plan = ImagePlan::new(DacRect::new(4000.0, 4000.0, 12000.0, 12000.0), 48, 8, 2);
    let mut c = UsbCore::open(UsbBoard::Rtl.build().unwrap(), sem(), info()).unwrap();
    let u = acquire_image(&mut c, &plan).unwrap();
    assert!(u.missing > 0);
    // The image's own count (pixels that never arrived) is the core's PIXDROP counter, read fresh from STATUS
    // (the loop's `hw_pixdrop` comes from the newest STATUS during the raster and may miss the last drops).
    let s = c.link().status(std::time::Duration::from_millis(1)).unwrap();
    assert_eq!(u.pixdrop, s.cnt_pixdrop as u64);
    assert!(u.hw_pixdrop <= u.pixdrop);
}

#[test]
fn golden_board_gives_the_same_image() {
    let plan = ImagePlan::new(DacRect::new(2000.0, 6000.0, 9000.0, 11000.0), 32, 24, USB_MIN_AVG);
    assert_eq!(differing(&usb(&plan, UsbBoard::Golden), &direct(&plan)), 0);
}
