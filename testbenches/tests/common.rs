//! Shared helpers of the integration tests: a lockstep co-simulation that also keeps every output by edge, so
//! that tests can check the spec's cycle timing on the RTL (the golden model is checked equal by lockstep).
#![allow(dead_code)]

use scan_iface::{enc28, AdcSource, HwTask, Outputs, MODE_TRACK};
use scan_testbench::driver::RegWrite;
use scan_testbench::{Cosim, RunInfo};

pub struct Tb {
    pub c: Cosim<Box<dyn AdcSource>>,
    /// `outs[e]`: outputs after edge e (edge 0 is the reset edge).
    pub outs: Vec<Outputs>,
}

impl Tb {
    pub fn new(name: &str, src: impl AdcSource + 'static) -> Tb {
        let info = RunInfo {
            name: name.into(),
            seed: 0,
            replay: format!("cargo test --release -p scan-testbench --test directed -- {name} --exact"),
        };
        let c = Cosim::rtl_vs_golden(Box::new(src) as Box<dyn AdcSource>, info);
        let outs = vec![*c.outputs()];
        Tb { c, outs }
    }

    /// The edge the next step applies.
    pub fn edge(&self) -> u64 {
        self.c.drv.cycle()
    }

    pub fn step(&mut self) -> Outputs {
        let o = self.c.step();
        self.outs.push(o);
        o
    }

    pub fn run(&mut self, n: u64) {
        for _ in 0..n {
            self.step();
        }
    }

    pub fn run_until_idle(&mut self, max: u64) {
        for _ in 0..max {
            let o = *self.c.outputs();
            if self.c.drv.queued() == 0 && o.busy == 0 && o.res_valid == 0 && o.pix_valid == 0 {
                return;
            }
            self.step();
        }
        panic!("core not idle after {max} cycles");
    }

    pub fn reg(&mut self, addr: u8, data: u32) {
        let e = self.edge();
        self.c.drv.push_reg(RegWrite { at_cycle: e, addr, data });
    }

    pub fn task(&mut self, t: HwTask) {
        self.c.drv.push_task(t);
    }

    /// Edge at which the k-th task was accepted into the task FIFO.
    pub fn accepted(&self, k: usize) -> u64 {
        self.c.drv.log.tasks[k].0
    }

    pub fn out(&self, e: u64) -> &Outputs {
        &self.outs[e as usize]
    }

    /// First edge >= from at which `pred` holds.
    pub fn first_edge(&self, from: u64, pred: impl Fn(&Outputs) -> bool) -> Option<u64> {
        (from as usize..self.outs.len()).find(|&e| pred(&self.outs[e])).map(|e| e as u64)
    }

    /// Assert RTL == golden so far (and write the report and waveform if not).
    pub fn assert_lockstep(&mut self) {
        self.c.finish().assert_clean();
    }
}

/// A raw task; positions and increments in DAC LSB (converted exactly when they are multiples of 2^-14).
#[allow(clippy::too_many_arguments)]
pub fn raw_task(x: f64, y: f64, dx: f64, dy: f64, n: u16, avg: u8, settle: u16, thresh: u16) -> HwTask {
    let q = |v: f64| (v * 16384.0).round() as i64;
    HwTask {
        x: q(x) as u32,
        y: q(y) as u32,
        dx: enc28(q(dx)),
        dy: enc28(q(dy)),
        n,
        avg,
        settle,
        thresh,
        id: 0x5a,
        mode: MODE_TRACK,
        cont: false,
    }
}

/// DAC code pair after an edge.
pub fn dac(o: &Outputs) -> (u16, u16) {
    (o.dac_x, o.dac_y)
}
