//! The noise-free tool template rendered from the specimen model is found, by the NCC matcher, where the tool
//! really is in a low-magnification image of the whole work cell acquired through the core in lockstep.

use scan_experiments::imaging::acquire_image;
use scan_experiments::rig::with_core;
use scan_firmware::imaging::{DacRect, ImagePlan};
use scan_testbench::RunInfo;
use scan_vision::{match_template, MatchConfig};
use sem_sim::{render_template, Sem, SemConfig, TemplateKind};

#[test]
fn rendered_tool_template_is_found_at_the_tool_in_an_acquired_image() {
    // Tungsten preset with its noise, 1 mm field over the 1 x 1 mm work cell: 256 x 256 pixels of 60 codes
    // (3.66 um), A = 4 samples along x and line averaging L = 4 across (16 samples per pixel: at A = 4 alone the
    // shot noise, about 250 LSB per pixel against the tool top's 590 LSB above the substrate, and the 1 um rim
    // hit or missed by a single row keep the peak NCC at 0.41, below the matcher's default 0.6). The tool (100 x 40 um, about 27 x 11 pixels) at (-180, 140) um; the gripper-like
    // decoy (one jaw, turned 1 rad), the ring-like distractor and 60 clutter particles are in the field too.
    let mut sem = Sem::new(SemConfig::ideal().with_scene(sem_sim::SceneConfig::workcell()), 3).unwrap();
    let (tx, ty) = (-180_000.0, 140_000.0);
    sem.set_tool_pose(tx, ty, 0.0).unwrap();
    let avg = 4;
    let plan = ImagePlan { line_avg: 4, ..ImagePlan::new(DacRect::new(512.0, 512.0, 15872.0, 15872.0), 256, 256, avg) };
    let info = RunInfo { name: "imaging-match".into(), seed: 3, replay: String::new() };
    let (img, sem) = with_core(sem, false, info, |c| Ok((acquire_image(c, &plan)?, c.sem_ref().clone()))).unwrap();
    assert_eq!(img.mismatching_cycles, 0);
    assert_eq!(img.pixdrop, 0);
    let pitch = plan.pitch().0; // codes per pixel
    let pixel_nm = pitch * sem.nm_per_lsb();
    let (tw, th) = (40, 20);
    let template = render_template(TemplateKind::Tool, pixel_nm, tw, th).unwrap();
    // scan-vision, the imaging and the templates share one `image` version: no conversion.
    let m = match_template(&img.image, &template, &MatchConfig::default()).unwrap();
    assert!(m.found, "{m:?}");
    // The template's reference point is at its pixel coordinate (tw/2, th/2) (the corner between the middle
    // pixels); image pixel i is centred at x0 + (i + c) pitch, c = (A - 1) / (2 A), and template pixel k at
    // (k + 1/2 - tw/2) pixels from the reference, so the reference lies at x0 + (corner + tw/2 + c - 1/2) pitch.
    let c = (avg as f64 - 1.0) / (2.0 * avg as f64);
    let ref_x = plan.roi.x0 + (m.best.x + tw as f64 / 2.0 + c - 0.5) * pitch;
    let ref_y = plan.roi.y0 + (m.best.y + th as f64 / 2.0 + c - 0.5) * pitch;
    let (sx, sy) = sem.dac_to_stage_nm(ref_x, ref_y);
    let err = (sx - tx).hypot(sy - ty);
    assert!(err < 0.5 * pixel_nm, "found at ({sx:.0}, {sy:.0}) nm, tool at ({tx}, {ty}): {err:.0} nm off");
}
