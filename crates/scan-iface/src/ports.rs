//! Per-cycle port values of `scan_core`, laid out `repr(C)` so that the RTL binding can pass them to C++ as one
//! struct per cycle. Every field holds the raw bits of its port, right-aligned; bits above the port width are
//! ignored by every consumer (the binding masks them, the golden model masks them).

/// Width in bits of a 14.14 position or increment.
pub const POS_BITS: u32 = 28;
/// Largest raw 14.14 position (16383.99993896 LSB).
pub const POS_MAX_RAW: u32 = (1 << POS_BITS) - 1;
/// Largest DAC / ADC code.
pub const CODE_MAX: u16 = (1 << 14) - 1;
/// Largest pixel count N.
pub const N_MAX: u32 = 1 << 14;
/// Largest log2 of the averaging A.
pub const AVG_LOG2_MAX: u8 = 14;
/// Largest beam delay D.
pub const DELAY_MAX: u8 = 63;

/// Default FIFO depths (SPEC section 3; the Verilator build and the golden model use these).
pub const TASK_DEPTH: usize = 4;
pub const RES_DEPTH: usize = 4;
pub const PIX_DEPTH: usize = 16;

/// Mode bit: emit a result record.
pub const MODE_TRACK: u8 = 0b01;
/// Mode bit: emit the pixel stream.
pub const MODE_IMAGE: u8 = 0b10;

/// Result record flag bits (`res_flags_o`, 4 bits; SPEC sections 6 and 12).
pub const RFLAG_SAT: u8 = 1 << 0;
pub const RFLAG_PIXDROP: u8 = 1 << 1;
pub const RFLAG_RAIL: u8 = 1 << 2;
pub const RFLAG_XFSAT: u8 = 1 << 3;

/// Sticky error flag bits (`err_o`, 5 bits; SPEC section 7), also the bit positions of an `ERR_CLEAR` write
/// (SPEC section 8: `wdata[4:0]`, XFSAT included).
pub const ERR_SAT: u8 = 1 << 0;
pub const ERR_PIXDROP: u8 = 1 << 1;
pub const ERR_BADTASK: u8 = 1 << 2;
pub const ERR_CFGERR: u8 = 1 << 3;
pub const ERR_XFSAT: u8 = 1 << 4;

/// Register addresses (`reg_addr_i`; SPEC section 8, the transform registers section 12, the refinement unit
/// section 14; 0xB..0xC are reserved).
pub const REG_DELAY: u8 = 0x0;
pub const REG_ERR_CLEAR: u8 = 0x1;
/// Beam transform shadow registers (SPEC section 12) and the commit that applies them atomically.
pub const REG_XF_M00: u8 = 0x2;
pub const REG_XF_M01: u8 = 0x3;
pub const REG_XF_M10: u8 = 0x4;
pub const REG_XF_M11: u8 = 0x5;
pub const REG_XF_CX: u8 = 0x6;
pub const REG_XF_CY: u8 = 0x7;
pub const REG_XF_OX: u8 = 0x8;
pub const REG_XF_OY: u8 = 0x9;
pub const REG_XF_COMMIT: u8 = 0xA;
/// Pipeline latency of the beam transform in edges: a position is on the DAC this many edges after the
/// position register holds it (SPEC section 12).
pub const XF_LATENCY: u64 = 3;
/// Refinement unit (SPEC section 14): EN, H (2H+1 candidates), base pixel B; busy_o must be 0.
pub const REG_REF_CFG: u8 = 0xD;
/// Refinement template write address (0..=255).
pub const REG_REF_TADDR: u8 = 0xE;
/// Refinement template entry (f in wdata[15:0], g in wdata[31:16]); the address then increments.
pub const REG_REF_TDATA: u8 = 0xF;
/// Template entries of the refinement unit (SPEC section 14).
pub const REF_TEMPLATE_LEN: usize = 256;
/// Largest H of `REF_CFG` (K = 2H+1 <= 31 candidates).
pub const REF_H_MAX: u8 = 15;
/// Transform coefficient 1.0 in signed 2.16.
pub const XF_ONE: i32 = 1 << 16;

/// Inputs of one clock edge.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Inputs {
    pub task_x: u32,
    pub task_y: u32,
    /// 28-bit two's complement.
    pub task_dx: u32,
    /// 28-bit two's complement.
    pub task_dy: u32,
    pub reg_wdata: u32,
    pub task_n: u16,
    pub task_settle: u16,
    pub task_thresh: u16,
    pub adc: u16,
    pub rst: u8,
    pub task_valid: u8,
    pub task_avg: u8,
    pub task_id: u8,
    pub task_mode: u8,
    pub task_cont: u8,
    pub reg_we: u8,
    pub reg_addr: u8,
    pub res_ready: u8,
    pub pix_ready: u8,
    pub _pad: [u8; 2],
}

/// Outputs after one clock edge.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Outputs {
    pub res_sw: u64,
    /// Refinement fields of the result FIFO head (SPEC section 14): `res_rf`/`res_rg` 40-bit two's complement
    /// (raw bits, right-aligned), `res_rk` (below) 5-bit, `res_rok` 1-bit. The field order is the binding
    /// generator's (crates/vl-bind: by storage size, then port order, padded with `_pad`).
    pub res_rf: u64,
    pub res_rg: u64,
    pub res_sv: u32,
    pub res_rp: u32,
    pub dac_x: u16,
    pub dac_y: u16,
    pub res_pmin: u16,
    pub res_pmax: u16,
    pub res_count: u16,
    pub res_nabove: u16,
    pub pix_value: u16,
    pub pix_index: u16,
    pub cnt_sat: u16,
    pub cnt_pixdrop: u16,
    pub cnt_badtask: u16,
    pub cnt_cfgerr: u16,
    pub cnt_xfsat: u16,
    pub task_ready: u8,
    pub res_valid: u8,
    pub res_id: u8,
    pub res_flags: u8,
    pub res_rok: u8,
    pub res_rk: u8,
    pub pix_valid: u8,
    pub pix_id: u8,
    pub pix_last: u8,
    pub busy: u8,
    pub err: u8,
    pub delay: u8,
    pub _pad: [u8; 2],
}

/// One output port: its name, its width, and how to read it from [`Outputs`]. Used to compare and to trace.
#[derive(Clone, Copy)]
pub struct PortDesc {
    pub name: &'static str,
    pub width: u32,
    pub get: fn(&Outputs) -> u64,
}

impl std::fmt::Debug for PortDesc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}[{}]", self.name, self.width)
    }
}

macro_rules! ports {
    ($( $name:ident : $w:expr ),* $(,)?) => {
        /// Every output port of `scan_core` with its SPEC section 3 width, in port-list order.
        pub const OUTPUT_PORTS: &[PortDesc] = &[
            $( PortDesc { name: concat!(stringify!($name), "_o"), width: $w, get: |o: &Outputs| o.$name as u64 } ),*
        ];
    };
}

ports! {
    task_ready: 1, dac_x: 14, dac_y: 14,
    res_valid: 1, res_id: 8, res_sw: 48, res_sv: 32, res_pmin: 14, res_pmax: 14, res_count: 15, res_nabove: 15,
    res_flags: 4,
    pix_valid: 1, pix_value: 14, pix_index: 14, pix_id: 8, pix_last: 1,
    busy: 1, err: 5, cnt_sat: 16, cnt_pixdrop: 16, cnt_badtask: 16, cnt_cfgerr: 16, cnt_xfsat: 16, delay: 6,
    res_rok: 1, res_rk: 5, res_rp: 28, res_rf: 40, res_rg: 40,
}

macro_rules! in_ports {
    ($( $name:ident : $w:expr ),* $(,)?) => {
        /// Every input port of `scan_core` except the clock, with its SPEC section 3 width.
        pub const INPUT_PORTS: &[(&str, u32, fn(&Inputs) -> u64)] = &[
            $( (concat!(stringify!($name), "_i"), $w, |i: &Inputs| i.$name as u64) ),*
        ];
    };
}

in_ports! {
    rst: 1, task_valid: 1, task_x: 28, task_y: 28, task_dx: 28, task_dy: 28, task_n: 15, task_avg: 4,
    task_settle: 16, task_thresh: 14, task_id: 8, task_mode: 2, task_cont: 1,
    reg_we: 1, reg_addr: 4, reg_wdata: 32, adc: 14, res_ready: 1, pix_ready: 1,
}

impl Inputs {
    /// The same inputs with every field masked to its port width.
    pub fn masked(&self) -> Inputs {
        fn m32(v: u32, w: u32) -> u32 {
            if w >= 32 {
                v
            } else {
                v & ((1u32 << w) - 1)
            }
        }
        Inputs {
            task_x: m32(self.task_x, 28),
            task_y: m32(self.task_y, 28),
            task_dx: m32(self.task_dx, 28),
            task_dy: m32(self.task_dy, 28),
            reg_wdata: self.reg_wdata,
            task_n: (self.task_n & 0x7fff),
            task_settle: self.task_settle,
            task_thresh: self.task_thresh & CODE_MAX,
            adc: self.adc & CODE_MAX,
            rst: self.rst & 1,
            task_valid: self.task_valid & 1,
            task_avg: self.task_avg & 0xf,
            task_id: self.task_id,
            task_mode: self.task_mode & 3,
            task_cont: self.task_cont & 1,
            reg_we: self.reg_we & 1,
            reg_addr: self.reg_addr & 0xf,
            res_ready: self.res_ready & 1,
            pix_ready: self.pix_ready & 1,
            _pad: [0; 2],
        }
    }

    /// Put a task's port fields on the task stream (sets `task_valid`).
    pub fn with_task(mut self, t: &crate::HwTask) -> Inputs {
        self.task_valid = 1;
        self.task_x = t.x;
        self.task_y = t.y;
        self.task_dx = t.dx;
        self.task_dy = t.dy;
        self.task_n = t.n;
        self.task_avg = t.avg;
        self.task_settle = t.settle;
        self.task_thresh = t.thresh;
        self.task_id = t.id;
        self.task_mode = t.mode;
        self.task_cont = t.cont as u8;
        self
    }
}

/// A result record as popped from the result stream.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ResultRecord {
    pub id: u8,
    pub sw: u64,
    pub sv: u32,
    pub pmin: u16,
    pub pmax: u16,
    pub count: u16,
    pub nabove: u16,
    pub flags: u8,
    /// The refinement unit's sums (SPEC section 14); all zero when the line was not refined.
    pub refine: RefineSums,
}

/// The refinement fields of a record (SPEC section 14), decoded to signed integers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RefineSums {
    /// The line was refined (`res_rok_o`).
    pub ok: bool,
    /// Best candidate k* (-15 ..= 15).
    pub k: i8,
    /// P = sum of all pixels of the line.
    pub p: u32,
    /// F at k* (sum of p_i f_j).
    pub f: i64,
    /// G at k* (sum of p_i g_j).
    pub g: i64,
}

impl RefineSums {
    /// Decode the raw port bits.
    pub fn from_outputs(o: &Outputs) -> RefineSums {
        let s40 = |v: u64| ((v << 24) as i64) >> 24;
        RefineSums {
            ok: o.res_rok & 1 != 0,
            k: (((o.res_rk & 0x1f) << 3) as i8) >> 3,
            p: o.res_rp & ((1 << 28) - 1),
            f: s40(o.res_rf),
            g: s40(o.res_rg),
        }
    }

    /// The raw port bits of these fields (the inverse of [`RefineSums::from_outputs`]): (rok, rk, rp, rf, rg).
    pub fn to_bits(&self) -> (u8, u8, u32, u64, u64) {
        let m40 = |v: i64| (v as u64) & ((1u64 << 40) - 1);
        (self.ok as u8, (self.k as u8) & 0x1f, self.p, m40(self.f), m40(self.g))
    }
}

impl ResultRecord {
    /// The record at the result port, if `res_valid_o` is set.
    pub fn from_outputs(o: &Outputs) -> Option<ResultRecord> {
        (o.res_valid != 0).then_some(ResultRecord {
            id: o.res_id,
            sw: o.res_sw,
            sv: o.res_sv,
            pmin: o.res_pmin,
            pmax: o.res_pmax,
            count: o.res_count,
            nabove: o.res_nabove,
            flags: o.res_flags,
            refine: RefineSums::from_outputs(o),
        })
    }

    /// The centre of gravity in pixel units, `sw / sv`, or `None` when no pixel was above the threshold.
    pub fn cog(&self) -> Option<f64> {
        (self.sv != 0).then(|| self.sw as f64 / self.sv as f64)
    }
}

/// A pixel as popped from the pixel stream.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Pixel {
    pub value: u16,
    pub index: u16,
    pub id: u8,
    pub last: bool,
}

impl Pixel {
    pub fn from_outputs(o: &Outputs) -> Option<Pixel> {
        (o.pix_valid != 0).then_some(Pixel {
            value: o.pix_value,
            index: o.pix_index,
            id: o.pix_id,
            last: o.pix_last != 0,
        })
    }
}

/// Anything with the cycle interface of `scan_core`: the RTL binding and the golden model both implement it.
pub trait ScanCoreModel {
    /// Apply `inputs` at one rising clock edge and return the outputs after it.
    fn step(&mut self, inputs: &Inputs) -> Outputs;
    /// The outputs after the last edge (the reset state before the first).
    fn outputs(&self) -> Outputs;
    /// One edge per element of `inputs`, the outputs after each into `outputs` (same length): the same as
    /// calling [`ScanCoreModel::step`] for each in turn, which is the default. A model behind a foreign-function
    /// boundary (the RTL binding) runs the whole batch in one call.
    fn step_batch(&mut self, inputs: &[Inputs], outputs: &mut [Outputs]) {
        assert_eq!(inputs.len(), outputs.len(), "step_batch: one output per input");
        for (i, o) in inputs.iter().zip(outputs.iter_mut()) {
            *o = self.step(i);
        }
    }
}
