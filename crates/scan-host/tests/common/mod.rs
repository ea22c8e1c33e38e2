//! Shared test helpers: a memoryless ADC source and the core's golden model driven directly (no board, no
//! host path), the reference the board paths are compared with.
#![allow(dead_code)]

use scan_golden::Golden;
use scan_iface::{AdcSource, HwTask, Inputs, Pixel, ResultRecord, ScanCoreModel, REG_DELAY};

/// A code that depends on the DAC position alone (no lag, no noise, no state), so that pixel values and records
/// depend only on where the beam is when each sample is taken, not on when a task entered the core.
pub struct PositionSource;

impl AdcSource for PositionSource {
    fn sample(&mut self, x: u16, y: u16) -> u16 {
        let h = (x as u32).wrapping_mul(2_654_435_761) ^ (y as u32).wrapping_mul(40_503);
        ((h >> 7) & 0x3fff) as u16
    }
}

/// The golden core alone: DELAY = `delay`, the tasks fed as the task FIFO accepts them, results and pixels
/// popped every cycle, ADC from `src` on the core's own DAC outputs; runs until idle with everything popped.
pub fn direct(
    tasks: &[HwTask],
    delay: u32,
    src: &mut dyn AdcSource,
    max_cycles: u64,
) -> (Vec<ResultRecord>, Vec<Pixel>) {
    let mut g = Golden::new();
    let mut o = g.step(&Inputs { rst: 1, ..Inputs::default() });
    o = g.step(&Inputs {
        reg_we: 1,
        reg_addr: REG_DELAY,
        reg_wdata: delay,
        adc: src.sample(o.dac_x, o.dac_y),
        ..Inputs::default()
    });
    assert_eq!(o.delay as u32, delay);
    let (mut res, mut pix) = (Vec::new(), Vec::new());
    let mut next = 0;
    for cyc in 0..max_cycles {
        let mut inp = Inputs { adc: src.sample(o.dac_x, o.dac_y), res_ready: 1, pix_ready: 1, ..Inputs::default() };
        if next < tasks.len() {
            inp = inp.with_task(&tasks[next]);
        }
        if let Some(r) = ResultRecord::from_outputs(&o) {
            res.push(r);
        }
        if let Some(p) = Pixel::from_outputs(&o) {
            pix.push(p);
        }
        if next < tasks.len() && o.task_ready != 0 {
            next += 1;
        }
        o = g.step(&inp);
        if next == tasks.len() && o.busy == 0 && o.res_valid == 0 && o.pix_valid == 0 && cyc > 8 {
            return (res, pix);
        }
    }
    panic!("the direct golden run did not finish in {max_cycles} cycles");
}
