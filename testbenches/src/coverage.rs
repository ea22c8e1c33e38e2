//! Functional coverage of `scan_core`: named cover points and crosses over what the lockstep sees.
//!
//! The lockstep proves that RTL and golden model agree on whatever the stimulus reaches; this module says *what*
//! it reached. Every point names the `rtl/SPEC.md` section whose behaviour it exercises.
//!
//! # What a point is observed from
//!
//! * **Ports and transactions** (most points): the inputs of each edge (task transfers, register writes, resets,
//!   consumer readiness, the ADC code) and the outputs before and after it (flags, counters, `delay_o`, stream
//!   valids, the flags of each popped record).
//! * **The golden model's probe** ([`scan_golden::Golden::probe`], a read-only copy of internal state taken
//!   after each edge) where the ports cannot tell: which engine path a pop took, which sample of a pixel a
//!   saturating step produced, FIFO occupancies (full), a TRACK head waiting for a result credit, whether an edge
//!   pairs `adc_i` with a sample. The probe is not called by [`crate::Cosim::step`]; only the covered stepping
//!   ([`crate::Cosim::step_covered`]) pays for it, so coverage costs nothing when it is off.
//!
//! A point is a predicate over one edge (inputs, outputs before and after, probe before and after); crosses are
//! points whose predicate combines two dimensions (mode x start, axis x direction x sample position, commit x
//! engine state). [`Coverage`] counts hits per point; [`Coverage::missed`] lists the points never hit.

use scan_golden::{Golden, Probe, ProbeState};
use scan_iface::{
    HwTask, Inputs, Outputs, AVG_LOG2_MAX, CODE_MAX, MODE_IMAGE, MODE_TRACK, N_MAX, POS_MAX_RAW, REF_TEMPLATE_LEN,
    REG_DELAY, REG_ERR_CLEAR, REG_REF_CFG, REG_REF_TADDR, REG_REF_TDATA, REG_XF_COMMIT, RFLAG_PIXDROP, RFLAG_RAIL,
    RFLAG_SAT, RFLAG_XFSAT, XF_ONE,
};
use std::collections::VecDeque;

/// One named cover point.
#[derive(Clone, Copy, Debug)]
pub struct CoverPoint {
    /// Dotted name, e.g. `engine.continue_after_finish`.
    pub name: &'static str,
    /// The `rtl/SPEC.md` section(s) whose behaviour the point exercises.
    pub spec: &'static str,
    /// What has to happen at one edge for a hit.
    pub what: &'static str,
}

macro_rules! cover_points {
    ($( $id:ident = $name:literal, $spec:literal, $what:literal; )*) => {
        /// Cover point identifiers, in [`POINTS`] order.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        #[repr(usize)]
        pub enum Cp { $($id),* }
        /// Every cover point.
        pub const POINTS: &[CoverPoint] = &[ $( CoverPoint { name: $name, spec: $spec, what: $what } ),* ];
    };
}

cover_points! {
    // Engine paths (section 5; pops: section 4).
    JumpFromIdle = "engine.jump_from_idle", "5", "a non-continue valid task popped while IDLE";
    JumpSettle0 = "engine.jump_settle_0", "5", "a jump with settle 0: sample 0 shown after the pop edge";
    Settle = "engine.settle", "5", "a jump with settle > 0 enters SETTLE";
    Step = "engine.step", "5", "a sample step k -> k+1";
    ContinueFromIdle = "engine.continue_from_idle", "5", "a continue task popped while IDLE (sample 0 = rest position)";
    ContinueAfterFinish = "engine.continue_after_finish", "5", "a continue task popped at L+1 (sample 0 = final step)";
    FinalStep = "engine.final_step", "5", "a finishing task followed by no pop takes the final step and goes IDLE";
    FinalStepAfterInvalid = "engine.final_step_after_invalid", "4, 5", "an invalid task popped at L+1: the final step is still taken";
    BackToBack = "engine.back_to_back_jump", "5, 10", "a non-continue task popped at L+1 (its jump replaces the final step)";
    // Tasks (section 4; fields: section 3).
    ModeTrack = "task.mode_track", "3, 4", "valid TRACK-only task popped";
    ModeImage = "task.mode_image", "3, 6", "valid IMAGE-only task popped";
    ModeBoth = "task.mode_both", "3, 6", "valid TRACK|IMAGE task popped";
    Mode0 = "task.mode_0", "4", "valid raw task with mode 0 popped (executed, emits nothing)";
    JumpTrack = "task.cross.jump_x_track", "4, 5", "cross start x mode: jump, TRACK";
    JumpImage = "task.cross.jump_x_image", "4, 5", "cross start x mode: jump, IMAGE";
    JumpBoth = "task.cross.jump_x_both", "4, 5", "cross start x mode: jump, both";
    ContTrack = "task.cross.continue_x_track", "4, 5", "cross start x mode: continue, TRACK";
    ContImage = "task.cross.continue_x_image", "4, 5", "cross start x mode: continue, IMAGE";
    ContBoth = "task.cross.continue_x_both", "4, 5", "cross start x mode: continue, both";
    N1 = "task.n.1", "3, 6", "N = 1";
    N2To16 = "task.n.2_16", "3, 6", "N in 2 ..= 16";
    N17To256 = "task.n.17_256", "3, 6", "N in 17 ..= 256";
    N257To2048 = "task.n.257_2048", "3, 6", "N in 257 ..= 2048";
    N2049To16383 = "task.n.2049_16383", "3, 6", "N in 2049 ..= 16383";
    N16384 = "task.n.16384", "3, 6", "N = 16384";
    ImageNOver2048 = "task.cross.image_x_n_over_2048", "6", "an IMAGE line with N > 2048";
    A1 = "task.a.1", "3, 6", "A = 1";
    A2To128 = "task.a.2_128", "3, 6", "A in 2 ..= 128";
    A256To8192 = "task.a.256_8192", "3, 6", "A in 256 ..= 8192";
    A16384 = "task.a.16384", "3, 6", "A = 16384 (> 8192)";
    Settle0 = "task.settle.0", "3, 5", "jump with settle 0";
    Settle1To200 = "task.settle.1_200", "3, 5", "jump with settle in 1 ..= 200";
    Settle201To65534 = "task.settle.201_65534", "3, 5", "jump with settle in 201 ..= 65534";
    Settle65535 = "task.settle.65535", "3, 5", "jump with settle 65535";
    InvalidN0 = "task.invalid.n_0", "4", "invalid task popped: N = 0";
    InvalidNBig = "task.invalid.n_over_16384", "4", "invalid task popped: N > 16384";
    InvalidAvg = "task.invalid.avg_over_14", "4", "invalid task popped: avg > 14";
    // Beam delay (sections 6, 8).
    LineDelay0 = "delay.line_at_0", "6, 8", "a valid task popped with D = 0";
    LineDelay1 = "delay.line_at_1", "6, 8", "a valid task popped with D = 1";
    LineDelay63 = "delay.line_at_63", "6, 8", "a valid task popped with D = 63";
    DelayChanged = "delay.changed_between_lines", "6, 8", "a valid task popped with a D other than the previous line's";
    DelayAccepted = "delay.write_accepted", "8", "DELAY write accepted (idle, wdata < 64)";
    DelayRefusedBusy = "delay.refused_busy", "8", "DELAY write refused because busy_o (CFGERR)";
    DelayRefusedRange = "delay.refused_over_63", "8", "DELAY write refused because wdata >= 64 while idle (CFGERR)";
    // Status flags and counters (section 7; ERR_CLEAR: section 8).
    SatRaised = "err.sat.raised", "5, 7", "err_o[0] 0 -> 1";
    SatCleared = "err.sat.cleared", "7, 8", "err_o[0] 1 -> 0 (ERR_CLEAR)";
    PixdropRaised = "err.pixdrop.raised", "6, 7", "err_o[1] 0 -> 1";
    PixdropCleared = "err.pixdrop.cleared", "7, 8", "err_o[1] 1 -> 0";
    BadtaskRaised = "err.badtask.raised", "4, 7", "err_o[2] 0 -> 1";
    BadtaskCleared = "err.badtask.cleared", "7, 8", "err_o[2] 1 -> 0";
    CfgerrRaised = "err.cfgerr.raised", "7, 8", "err_o[3] 0 -> 1";
    CfgerrCleared = "err.cfgerr.cleared", "7, 8", "err_o[3] 1 -> 0";
    XfsatRaised = "err.xfsat.raised", "12", "err_o[4] 0 -> 1";
    XfsatCleared = "err.xfsat.cleared", "8, 12", "err_o[4] 1 -> 0 (ERR_CLEAR bit 4)";
    ClearWithEvent = "err.clear_and_event_same_edge", "7", "ERR_CLEAR of a kind and its event at one edge: counter 1 after";
    CntSatInc = "cnt.sat.incremented", "7", "cnt_sat_o increments";
    CntSatCleared = "cnt.sat.cleared", "7, 8", "cnt_sat_o > 0 -> 0";
    CntSatMax = "cnt.sat.reached_65535", "7", "cnt_sat_o 65534 -> 65535";
    CntPixdropInc = "cnt.pixdrop.incremented", "7", "cnt_pixdrop_o increments";
    CntPixdropCleared = "cnt.pixdrop.cleared", "7, 8", "cnt_pixdrop_o > 0 -> 0";
    CntPixdropMax = "cnt.pixdrop.reached_65535", "7", "cnt_pixdrop_o 65534 -> 65535";
    CntBadtaskInc = "cnt.badtask.incremented", "7", "cnt_badtask_o increments";
    CntBadtaskCleared = "cnt.badtask.cleared", "7, 8", "cnt_badtask_o > 0 -> 0";
    CntBadtaskMax = "cnt.badtask.reached_65535", "7", "cnt_badtask_o 65534 -> 65535";
    CntCfgerrInc = "cnt.cfgerr.incremented", "7", "cnt_cfgerr_o increments";
    CntCfgerrCleared = "cnt.cfgerr.cleared", "7, 8", "cnt_cfgerr_o > 0 -> 0";
    CntCfgerrMax = "cnt.cfgerr.reached_65535", "7", "cnt_cfgerr_o 65534 -> 65535";
    CntXfsatInc = "cnt.xfsat.incremented", "12", "cnt_xfsat_o increments";
    CntXfsatCleared = "cnt.xfsat.cleared", "8, 12", "cnt_xfsat_o > 0 -> 0";
    CntXfsatMax = "cnt.xfsat.reached_65535", "12", "cnt_xfsat_o 65534 -> 65535";
    // FIFOs and credits (sections 4, 6, 10).
    TaskFull = "fifo.task.full", "3, 4", "task FIFO holds TASK_DEPTH tasks (task_ready_o = 0)";
    TaskBackpressure = "fifo.task.backpressure", "1, 4", "task_valid_i while task_ready_o = 0";
    TaskDrained = "fifo.task.drained", "4", "task FIFO goes from non-empty to empty";
    TaskPushPop = "fifo.task.push_and_pop", "4", "a task pushed and another popped at one edge";
    ResFull = "fifo.res.full", "4, 6", "result FIFO holds RES_DEPTH records";
    ResBackpressure = "fifo.res.backpressure", "6", "res_valid_o while res_ready_i = 0";
    ResDrained = "fifo.res.drained", "6", "res_valid_o 1 -> 0";
    ResPushPop = "fifo.res.push_and_pop", "6", "a record pushed and the head popped at one edge";
    CreditWait = "credit.exhausted_wait", "4, 10", "engine ready, TRACK head, pending + res_count = RES_DEPTH: no pop";
    CreditWaitInvalid = "credit.invalid_head_waits", "4", "as above with an invalid TRACK head (the check applies to it)";
    PixFull = "fifo.pix.full", "6", "pixel FIFO holds PIX_DEPTH pixels";
    PixBackpressure = "fifo.pix.backpressure", "6", "pix_valid_o while pix_ready_i = 0";
    PixDrained = "fifo.pix.drained", "6", "pix_valid_o 1 -> 0";
    PixPushPop = "fifo.pix.push_and_pop", "6", "a pixel pushed and the head popped at one edge";
    PixDropWhilePop = "fifo.pix.drop_while_popping", "6", "a pixel dropped at an edge that pops the full FIFO (a pop makes no room)";
    // Saturation (section 5): axis x direction x position of the sample in its pixel.
    SatXLowLast = "sat.x_low.last_sample", "5", "x step below 0 onto the last sample of a pixel";
    SatXLowMid = "sat.x_low.middle_sample", "5", "x step below 0 onto a non-last sample of a pixel (A > 1)";
    SatXHighLast = "sat.x_high.last_sample", "5", "x step above 2^28-1 onto the last sample of a pixel";
    SatXHighMid = "sat.x_high.middle_sample", "5", "x step above 2^28-1 onto a non-last sample (A > 1)";
    SatYLowLast = "sat.y_low.last_sample", "5", "y step below 0 onto the last sample of a pixel";
    SatYLowMid = "sat.y_low.middle_sample", "5", "y step below 0 onto a non-last sample (A > 1)";
    SatYHighLast = "sat.y_high.last_sample", "5", "y step above 2^28-1 onto the last sample of a pixel";
    SatYHighMid = "sat.y_high.middle_sample", "5", "y step above 2^28-1 onto a non-last sample (A > 1)";
    SatBothAxes = "sat.both_axes_one_step", "5", "one step saturates both axes (one event)";
    SatFinalStep = "sat.final_step", "5", "a final step followed by nothing saturates";
    SatContinue = "sat.continue_after_saturating_final_step", "5", "a continue task popped at L+1 whose sample 0 (the final step) saturates";
    // Beam transform (section 12).
    CommitIdle = "xf.commit_idle", "12", "XF_COMMIT accepted while busy_o = 0";
    CommitScanning = "xf.commit_scanning", "12", "XF_COMMIT accepted while the engine is in SCAN";
    CommitNonIdentity = "xf.commit_non_identity", "12", "committed matrix is not the identity";
    CommitGeneral = "xf.commit_general_matrix", "12", "committed matrix is not a scaled rotation (m00 != m11 or m01 != -m10)";
    CommitCentreNeOffset = "xf.commit_centre_ne_offset", "12", "committed centre differs from the offset on both axes";
    // Register refusals (sections 8, 12).
    ErrClearRefused = "reg.err_clear_refused", "8", "ERR_CLEAR with wdata[31:5] != 0 (CFGERR)";
    XfCoefRefused = "reg.xf_coef_refused", "12", "XF_M.. write not the sign extension of 18 bits (CFGERR)";
    XfCentreRefused = "reg.xf_centre_refused", "12", "XF_C. write >= 2^28 (CFGERR)";
    XfOffsetRefused = "reg.xf_offset_refused", "12", "XF_O. write not the sign extension of 16 bits (CFGERR)";
    CommitRefused = "reg.xf_commit_refused", "12", "XF_COMMIT with wdata != 1 (CFGERR)";
    ReservedAddr = "reg.reserved_address", "8, 12", "write to 0xB ..= 0xC (CFGERR)";
    // Records and ADC codes (section 6).
    RecSat = "record.flag_sat", "5, 6", "a popped record with SAT";
    RecPixdrop = "record.flag_pixdrop", "6", "a popped record with PIXDROP";
    RecRail = "record.flag_rail", "6", "a popped record with RAIL";
    RecXfsat = "record.flag_xfsat", "12", "a popped record with XFSAT";
    RailLow = "adc.rail_0", "6", "ADC code 0 paired with a sample";
    RailHigh = "adc.rail_16383", "6", "ADC code 16383 paired with a sample";
    // Reset (sections 1, 9).
    ResetEngineActive = "reset.engine_active", "1, 9", "reset while the engine is in SETTLE or SCAN";
    ResetLinesInFlight = "reset.lines_in_flight", "1, 9", "reset while a popped line is not complete";
    ResetTasksQueued = "reset.tasks_queued", "1, 9", "reset with tasks in the task FIFO";
    ResetOutputsPending = "reset.outputs_pending", "1, 9", "reset with records or pixels in their FIFOs";
    // Refinement unit (section 14; the paragraph in brackets). The monitor keeps a shadow of REF_CFG, TADDR and
    // the template's f half from the accepted writes (the probe does not carry them) and checks each popped
    // record's res_rok_o against it (a disagreement counts in `monitor_disagreements`).
    RefCfgEnable = "ref.cfg.enable", "14", "[Registers] REF_CFG accepted with EN = 1";
    RefCfgDisable = "ref.cfg.disable_after_enable", "14", "[Registers] REF_CFG accepted with EN = 0 while EN was 1 (EN toggled between tasks)";
    RefCfgRefusedBusy = "ref.cfg.refused_busy", "14", "[Registers] REF_CFG refused because busy_o (CFGERR)";
    RefCfgRefusedRange = "ref.cfg.refused_high_bits", "14", "[Registers] REF_CFG refused because wdata[31:19] != 0 while idle (CFGERR)";
    RefTaddrAccepted = "ref.taddr.accepted", "14", "[Registers] REF_TADDR accepted";
    RefTaddrRefusedBusy = "ref.taddr.refused_busy", "14", "[Registers] REF_TADDR refused because busy_o (CFGERR)";
    RefTaddrRefusedRange = "ref.taddr.refused_over_255", "14", "[Registers] REF_TADDR refused because wdata >= 256 while idle (CFGERR)";
    RefTdataIdle = "ref.tdata.written_idle", "14", "[Registers] REF_TDATA accepted (template written while idle)";
    RefTdataRefusedBusy = "ref.tdata.refused_busy", "14", "[Registers] REF_TDATA refused because busy_o (CFGERR)";
    RefTdataWrap = "ref.tdata.taddr_wraps", "14", "[Registers] REF_TDATA accepted at TADDR = 255 (TADDR wraps to 0)";
    RefLineRefined = "ref.line.refined", "14", "[Which lines] a TRACK line popped with EN = 1 and A >= K";
    RefLineFallback = "ref.line.a_below_k", "14", "[Which lines] a TRACK line popped with EN = 1 and A < K (CoG fallback)";
    RefLineDisabled = "ref.line.disabled", "14", "[Which lines] a TRACK line popped with EN = 0 after a template write";
    RefLineNoTrack = "ref.line.enabled_no_track", "14", "[Timing] an IMAGE-only or mode-0 line popped with EN = 1 (completes at f+4+K)";
    RefH0 = "ref.line.refined_h_0", "14", "[Registers] a refined line with H = 0 (K = 1)";
    RefHMax = "ref.line.refined_h_15", "14", "[Registers] a refined line with H = 15 (K = 31)";
    RefA1K1 = "ref.line.refined_a_1", "14", "[Which lines] a refined line with A = 1 (needs K = 1)";
    RefAEqK = "ref.line.refined_a_eq_k_rounded", "14", "[Which lines] a refined line with A the smallest power of 2 >= K, K > 1";
    RefCont = "ref.line.refined_continue", "14", "[Which lines] a refined continue line";
    RefWithImage = "ref.line.refined_with_image", "14", "[Timing] a refined TRACK|IMAGE line (pixels streamed as well)";
    RefDelay = "ref.line.refined_delay_over_0", "14", "[Sums] a refined line with D > 0";
    RefWindowEnd = "ref.line.template_end_inside", "14", "[Sums] a refined line whose pixels reach past j = 255 at k = -H";
    RefWindowOutside = "ref.line.template_beyond_line", "14", "[Sums] a refined line with N + H <= B (no pixel meets the template: all F_k = 0)";
    RefKLow = "ref.kstar.lowest", "14", "[Sums] a popped refined record with k* = -H, H > 0";
    RefKMid = "ref.kstar.middle", "14", "[Sums] a popped refined record with -H < k* < H";
    RefKHigh = "ref.kstar.highest", "14", "[Sums] a popped refined record with k* = H, H > 0";
    RefTie = "ref.kstar.tie", "14", "[Sums] a refined line, H > 0, whose F_k are all equal (template f all 0, or N + H <= B): k* = -H by the tie rule";
    RefRecRail = "ref.record.rail", "6, 14", "[Sums] a popped refined record with RAIL (rail codes in the sums)";
    RefRecSat = "ref.record.sat", "5, 14", "[Sums] a popped refined record with SAT (saturated positions)";
    RefRecFallback = "ref.record.not_refined_en", "14", "[Record fields] a popped record with res_rok_o = 0 of a line with EN = 1";
    RefResetInFlight = "ref.reset.refined_line_in_flight", "1, 14", "[Registers] reset while a refined line is not complete";
}

const ERR_RAISED: [Cp; 5] = [Cp::SatRaised, Cp::PixdropRaised, Cp::BadtaskRaised, Cp::CfgerrRaised, Cp::XfsatRaised];
const ERR_CLEARED: [Cp; 5] =
    [Cp::SatCleared, Cp::PixdropCleared, Cp::BadtaskCleared, Cp::CfgerrCleared, Cp::XfsatCleared];
const CNT_INC: [Cp; 5] = [Cp::CntSatInc, Cp::CntPixdropInc, Cp::CntBadtaskInc, Cp::CntCfgerrInc, Cp::CntXfsatInc];
const CNT_CLEARED: [Cp; 5] =
    [Cp::CntSatCleared, Cp::CntPixdropCleared, Cp::CntBadtaskCleared, Cp::CntCfgerrCleared, Cp::CntXfsatCleared];
const CNT_MAX: [Cp; 5] = [Cp::CntSatMax, Cp::CntPixdropMax, Cp::CntBadtaskMax, Cp::CntCfgerrMax, Cp::CntXfsatMax];
/// `[axis][high][last]`.
const SAT_AXIS: [[[Cp; 2]; 2]; 2] = [
    [[Cp::SatXLowMid, Cp::SatXLowLast], [Cp::SatXHighMid, Cp::SatXHighLast]],
    [[Cp::SatYLowMid, Cp::SatYLowLast], [Cp::SatYHighMid, Cp::SatYHighLast]],
];

fn counters(o: &Outputs) -> [u16; 5] {
    [o.cnt_sat, o.cnt_pixdrop, o.cnt_badtask, o.cnt_cfgerr, o.cnt_xfsat]
}

fn task_invalid(t: &HwTask) -> bool {
    t.n == 0 || t.n as u32 > N_MAX || t.avg > AVG_LOG2_MAX
}

/// Hit counts of every cover point, and the monitor state that connects consecutive edges.
#[derive(Clone, Debug)]
pub struct Coverage {
    hits: Vec<u64>,
    /// Edges sampled.
    pub edges: u64,
    pre: Probe,
    last_line_delay: Option<u8>,
    /// Events this edge as the monitor infers them (err_o bit positions), checked against the counters.
    inferred: u8,
    /// Edges where the inferred SAT or BADTASK event disagreed with the port counter (must stay 0).
    disagreements: u64,
    /// Shadow of the refinement unit's registers and of the template's f half (section 14).
    refu: RefShadow,
    /// One entry per popped TRACK line whose record is not popped yet, oldest first: `Some(H)` if it is
    /// refined, `None` if not, and whether EN was 1. Bounded: at most RES_DEPTH records and lines in flight.
    track_lines: VecDeque<(Option<u8>, bool)>,
}

/// What the monitor knows of the refinement unit, from the accepted register writes (SPEC section 14).
#[derive(Clone, Debug)]
struct RefShadow {
    en: bool,
    h: u8,
    b: u16,
    taddr: u8,
    f: Box<[i16; REF_TEMPLATE_LEN]>,
    /// A REF_TDATA write has been accepted since power-up.
    written: bool,
}

impl RefShadow {
    fn power_up() -> RefShadow {
        RefShadow { en: false, h: 0, b: 0, taddr: 0, f: Box::new([0; REF_TEMPLATE_LEN]), written: false }
    }

    /// Reset clears EN, H, B and TADDR and keeps the template.
    fn reset(&mut self) {
        self.en = false;
        self.h = 0;
        self.b = 0;
        self.taddr = 0;
    }

    fn refines(&self, t: &HwTask) -> bool {
        self.en && t.mode & MODE_TRACK != 0 && (1u32 << t.avg) > 2 * self.h as u32
    }
}

impl Default for Coverage {
    fn default() -> Self {
        Coverage::new()
    }
}

/// The summary of a coverage run: what `scangen cosim --coverage --json` writes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Summary {
    pub cover_points: usize,
    pub hit: usize,
    pub missed: Vec<&'static str>,
}

impl Coverage {
    /// A monitor for a core just out of reset.
    pub fn new() -> Coverage {
        Coverage {
            hits: vec![0; POINTS.len()],
            edges: 0,
            pre: Golden::new().probe(),
            last_line_delay: None,
            inferred: 0,
            disagreements: 0,
            refu: RefShadow::power_up(),
            track_lines: VecDeque::new(),
        }
    }

    #[inline]
    fn hit(&mut self, p: Cp) {
        self.hits[p as usize] += 1;
    }

    /// Hits of the point named `name` (`None` if there is no such point).
    pub fn count(&self, name: &str) -> Option<u64> {
        POINTS.iter().position(|p| p.name == name).map(|k| self.hits[k])
    }

    /// Set the hit count of the point named `name` (to merge saved reports). Errors on an unknown name.
    pub fn set_count(&mut self, name: &str, hits: u64) -> Result<(), String> {
        let k = POINTS.iter().position(|p| p.name == name).ok_or_else(|| format!("unknown cover point `{name}`"))?;
        self.hits[k] = hits;
        Ok(())
    }

    /// Points and hit counts, in [`POINTS`] order.
    pub fn counts(&self) -> impl Iterator<Item = (&'static CoverPoint, u64)> + '_ {
        POINTS.iter().zip(self.hits.iter().copied())
    }

    /// Add another run's hits.
    pub fn merge(&mut self, other: &Coverage) {
        for (a, b) in self.hits.iter_mut().zip(&other.hits) {
            *a += b;
        }
        self.edges += other.edges;
        self.disagreements += other.disagreements;
    }

    /// Edges at which the SAT or BADTASK event the monitor inferred (from the probe and the inputs) disagreed
    /// with the port counters: a self-check of the monitor, 0 in every correct run.
    pub fn monitor_disagreements(&self) -> u64 {
        self.disagreements
    }

    /// Names of the points never hit.
    pub fn missed(&self) -> Vec<&'static str> {
        self.counts().filter(|(_, h)| *h == 0).map(|(p, _)| p.name).collect()
    }

    pub fn summary(&self) -> Summary {
        let missed = self.missed();
        Summary { cover_points: POINTS.len(), hit: POINTS.len() - missed.len(), missed }
    }

    /// Multi-line text: one line per point (hits, name, SPEC section), then the totals and the missed points.
    pub fn report(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        for (p, h) in self.counts() {
            let _ = writeln!(s, "  {:>12}  {:<48} SPEC {}", h, p.name, p.spec);
        }
        let _ = write!(s, "{}", self.summary());
        s
    }

    /// Sample one edge: its inputs, the outputs before and after it, and the golden model after it (whose
    /// [`Golden::probe`] is compared with the one kept from the previous edge).
    pub fn sample(&mut self, inputs: &Inputs, pre_o: &Outputs, post_o: &Outputs, g: &Golden) {
        let post = g.probe();
        let pre = std::mem::replace(&mut self.pre, post);
        self.edges += 1;
        let i = inputs.masked();
        if i.rst != 0 {
            if pre.state != ProbeState::Idle {
                self.hit(Cp::ResetEngineActive);
            }
            if pre.open_lines > 0 {
                self.hit(Cp::ResetLinesInFlight);
            }
            if pre.tasks_len > 0 {
                self.hit(Cp::ResetTasksQueued);
            }
            if pre.res_len + pre.pix_len > 0 {
                self.hit(Cp::ResetOutputsPending);
            }
            // Lines behind the res_len records already in the FIFO are still in flight.
            if self.track_lines.iter().skip(pre.res_len).any(|l| l.0.is_some()) {
                self.hit(Cp::RefResetInFlight);
            }
            self.track_lines.clear();
            self.refu.reset();
            self.last_line_delay = None;
            return;
        }
        self.inferred = 0;
        self.sample_tasks_and_engine(&i, pre_o, post_o, &pre, &post);
        self.sample_status(&i, pre_o, post_o);
        self.sample_regs(&i, pre_o, &pre, &post);
        self.sample_streams(&i, pre_o, post_o, &pre, &post);
    }

    fn sample_tasks_and_engine(&mut self, i: &Inputs, pre_o: &Outputs, post_o: &Outputs, pre: &Probe, post: &Probe) {
        let (task_depth, res_depth, _) = pre.depths;
        let push = i.task_valid != 0 && pre_o.task_ready != 0;
        if i.task_valid != 0 && pre_o.task_ready == 0 {
            self.hit(Cp::TaskBackpressure);
        }
        if post.tasks_len == task_depth {
            self.hit(Cp::TaskFull);
        }
        if pre.tasks_len > 0 && post.tasks_len == 0 {
            self.hit(Cp::TaskDrained);
        }
        let popped = pre.tasks_len + push as usize > post.tasks_len;
        if push && popped {
            self.hit(Cp::TaskPushPop);
        }
        let scanning = pre.state == ProbeState::Scan;
        let ready = pre.state == ProbeState::Idle || (scanning && pre.k + 1 == pre.m);
        let finishing = scanning && ready;
        let mut valid_pop = None;
        if popped {
            let t = pre.head.expect("a pop needs a head task");
            if task_invalid(&t) {
                self.inferred |= scan_iface::ERR_BADTASK;
                if t.n == 0 {
                    self.hit(Cp::InvalidN0);
                }
                if t.n as u32 > N_MAX {
                    self.hit(Cp::InvalidNBig);
                }
                if t.avg > AVG_LOG2_MAX {
                    self.hit(Cp::InvalidAvg);
                }
                if finishing {
                    self.hit(Cp::FinalStepAfterInvalid);
                }
            } else {
                valid_pop = Some(t);
                self.sample_valid_pop(&t, pre, post, post_o.delay);
            }
        } else if ready && pre.tasks_len > 0 {
            let t = pre.head.expect("non-empty task FIFO has a head");
            if t.mode & MODE_TRACK != 0 && pre.pending + pre.res_len >= res_depth {
                self.hit(Cp::CreditWait);
                if task_invalid(&t) {
                    self.hit(Cp::CreditWaitInvalid);
                }
            }
        }
        if scanning && !ready {
            self.hit(Cp::Step);
        }
        if finishing && valid_pop.is_none() {
            self.hit(Cp::FinalStep);
        }
        // Saturation: a step is taken for a sample (k -> k+1), a final step followed by nothing, or a final step
        // that becomes sample 0 of a continue task; a jump replaces the final step and never saturates.
        let cont_pop = valid_pop.filter(|t| t.cont);
        let step_taken = scanning && (!ready || valid_pop.is_none() || cont_pop.is_some());
        if !step_taken {
            return;
        }
        let out = |p: u32, d: i32| {
            let s = p as i64 + d as i64;
            (s < 0, s > POS_MAX_RAW as i64)
        };
        let axes = [out(pre.pos.0, pre.d.0), out(pre.pos.1, pre.d.1)];
        let sat = |a: (bool, bool)| a.0 || a.1;
        if !sat(axes[0]) && !sat(axes[1]) {
            return;
        }
        self.inferred |= scan_iface::ERR_SAT;
        if sat(axes[0]) && sat(axes[1]) {
            self.hit(Cp::SatBothAxes);
        }
        // The saturated position's place in its pixel (None: the final step followed by nothing).
        let place = if !ready {
            let amask = (1u32 << pre.avg) - 1;
            Some(((pre.k + 1) & amask == amask, pre.avg > 0))
        } else if let Some(t) = cont_pop {
            self.hit(Cp::SatContinue);
            Some((t.avg == 0, t.avg > 0))
        } else {
            self.hit(Cp::SatFinalStep);
            None
        };
        if let Some((last, multi)) = place {
            for (axis, &(low, high)) in axes.iter().enumerate() {
                for (dir, on) in [(0, low), (1, high)] {
                    if on && (last || multi) {
                        self.hit(SAT_AXIS[axis][dir][last as usize]);
                    }
                }
            }
        }
    }

    fn sample_valid_pop(&mut self, t: &HwTask, pre: &Probe, post: &Probe, delay: u8) {
        let mode = t.mode & 3;
        self.hit(match mode {
            0 => Cp::Mode0,
            MODE_TRACK => Cp::ModeTrack,
            MODE_IMAGE => Cp::ModeImage,
            _ => Cp::ModeBoth,
        });
        if mode != 0 {
            let cross = match (t.cont, mode) {
                (false, MODE_TRACK) => Cp::JumpTrack,
                (false, MODE_IMAGE) => Cp::JumpImage,
                (false, _) => Cp::JumpBoth,
                (true, MODE_TRACK) => Cp::ContTrack,
                (true, MODE_IMAGE) => Cp::ContImage,
                (true, _) => Cp::ContBoth,
            };
            self.hit(cross);
        }
        self.hit(match t.n {
            1 => Cp::N1,
            2..=16 => Cp::N2To16,
            17..=256 => Cp::N17To256,
            257..=2048 => Cp::N257To2048,
            2049..=16383 => Cp::N2049To16383,
            _ => Cp::N16384,
        });
        if mode & MODE_IMAGE != 0 && t.n > 2048 {
            self.hit(Cp::ImageNOver2048);
        }
        self.hit(match t.avg {
            0 => Cp::A1,
            1..=7 => Cp::A2To128,
            8..=13 => Cp::A256To8192,
            _ => Cp::A16384,
        });
        let from_idle = pre.state == ProbeState::Idle;
        if t.cont {
            self.hit(if from_idle { Cp::ContinueFromIdle } else { Cp::ContinueAfterFinish });
        } else {
            self.hit(if from_idle { Cp::JumpFromIdle } else { Cp::BackToBack });
            self.hit(match t.settle {
                0 => Cp::Settle0,
                1..=200 => Cp::Settle1To200,
                201..=65534 => Cp::Settle201To65534,
                _ => Cp::Settle65535,
            });
            if post.state == ProbeState::Settle {
                self.hit(Cp::Settle);
            } else if t.settle == 0 && post.state == ProbeState::Scan && post.k == 0 {
                self.hit(Cp::JumpSettle0);
            }
        }
        match delay {
            0 => self.hit(Cp::LineDelay0),
            1 => self.hit(Cp::LineDelay1),
            63 => self.hit(Cp::LineDelay63),
            _ => {}
        }
        if self.last_line_delay.is_some_and(|d| d != delay) {
            self.hit(Cp::DelayChanged);
        }
        self.last_line_delay = Some(delay);
        self.sample_refine_pop(t, delay);
    }

    /// A valid task popped: which refinement case its line is (section 14).
    fn sample_refine_pop(&mut self, t: &HwTask, delay: u8) {
        let (en, written, refined) = (self.refu.en, self.refu.written, self.refu.refines(t));
        let (h, b, n) = (self.refu.h as i64, self.refu.b as i64, t.n as i64);
        if t.mode & MODE_TRACK == 0 {
            if en {
                self.hit(Cp::RefLineNoTrack);
            }
            return;
        }
        self.track_lines.push_back((refined.then_some(h as u8), en));
        if !en {
            if written {
                self.hit(Cp::RefLineDisabled);
            }
            return;
        }
        if !refined {
            self.hit(Cp::RefLineFallback);
            return;
        }
        self.hit(Cp::RefLineRefined);
        if h == 0 {
            self.hit(Cp::RefH0);
        }
        if h == 15 {
            self.hit(Cp::RefHMax);
        }
        if t.avg == 0 {
            self.hit(Cp::RefA1K1);
        }
        if h > 0 && (1u32 << t.avg) < 2 * (2 * h as u32 + 1) {
            self.hit(Cp::RefAEqK);
        }
        if t.cont {
            self.hit(Cp::RefCont);
        }
        if t.mode & MODE_IMAGE != 0 {
            self.hit(Cp::RefWithImage);
        }
        if delay > 0 {
            self.hit(Cp::RefDelay);
        }
        // Pixel N-1 at k = -H has j = N-1-B+H.
        if n - 1 - b + h >= REF_TEMPLATE_LEN as i64 {
            self.hit(Cp::RefWindowEnd);
        }
        if n + h <= b {
            self.hit(Cp::RefWindowOutside);
        }
        if h > 0 && (n + h <= b || self.refu.f.iter().all(|&f| f == 0)) {
            self.hit(Cp::RefTie);
        }
    }

    /// A record popped: check res_rok_o against the shadow and place k* (section 14).
    fn sample_refine_record(&mut self, o: &Outputs) {
        let Some((line, en)) = self.track_lines.pop_front() else {
            self.disagreements += 1;
            return;
        };
        if (o.res_rok != 0) != line.is_some() {
            self.disagreements += 1;
        }
        if o.res_rok == 0 {
            if en {
                self.hit(Cp::RefRecFallback);
            }
            return;
        }
        let h = line.unwrap_or(0) as i8;
        let k = ((o.res_rk << 3) as i8) >> 3;
        if h > 0 && k == -h {
            self.hit(Cp::RefKLow);
        }
        if -h < k && k < h {
            self.hit(Cp::RefKMid);
        }
        if h > 0 && k == h {
            self.hit(Cp::RefKHigh);
        }
        if o.res_flags & RFLAG_RAIL != 0 {
            self.hit(Cp::RefRecRail);
        }
        if o.res_flags & RFLAG_SAT != 0 {
            self.hit(Cp::RefRecSat);
        }
    }

    fn sample_status(&mut self, i: &Inputs, pre_o: &Outputs, post_o: &Outputs) {
        let (c0, c1) = (counters(pre_o), counters(post_o));
        let clear = if i.reg_we != 0 && i.reg_addr == REG_ERR_CLEAR && i.reg_wdata >> 5 == 0 { i.reg_wdata } else { 0 };
        for b in 0..5 {
            let (was, now) = ((pre_o.err >> b) & 1, (post_o.err >> b) & 1);
            if was == 0 && now == 1 {
                self.hit(ERR_RAISED[b]);
            }
            if was == 1 && now == 0 {
                self.hit(ERR_CLEARED[b]);
            }
            if c1[b] > c0[b] {
                self.hit(CNT_INC[b]);
            }
            if c0[b] > 0 && c1[b] == 0 {
                self.hit(CNT_CLEARED[b]);
            }
            if c0[b] == u16::MAX - 1 && c1[b] == u16::MAX {
                self.hit(CNT_MAX[b]);
            }
            // Cleared and counted at one edge: 1 after it, which is neither the old count plus one nor 0.
            if clear & (1 << b) != 0 && c0[b] >= 1 && c1[b] == 1 {
                self.hit(Cp::ClearWithEvent);
            }
            // The monitor's own inference of SAT and BADTASK events (from the probe) against the counters.
            if (b == 0 || b == 2) && c0[b] < u16::MAX {
                let port = if clear & (1 << b) != 0 { c1[b] == 1 } else { c1[b] == c0[b] + 1 };
                if port != (self.inferred & (1 << b) != 0) {
                    self.disagreements += 1;
                }
            }
        }
    }

    fn sample_regs(&mut self, i: &Inputs, pre_o: &Outputs, pre: &Probe, post: &Probe) {
        if i.reg_we == 0 {
            return;
        }
        let d = i.reg_wdata;
        let sext = |bits: u32| (((d << (32 - bits)) as i32) >> (32 - bits)) as u32 == d;
        match i.reg_addr {
            REG_DELAY => self.hit(if pre_o.busy != 0 {
                Cp::DelayRefusedBusy
            } else if d >= 64 {
                Cp::DelayRefusedRange
            } else {
                Cp::DelayAccepted
            }),
            REG_ERR_CLEAR if d >> 5 != 0 => self.hit(Cp::ErrClearRefused),
            0x2..=0x5 if !sext(18) => self.hit(Cp::XfCoefRefused),
            0x6 | 0x7 if d >= 1 << 28 => self.hit(Cp::XfCentreRefused),
            0x8 | 0x9 if !sext(16) => self.hit(Cp::XfOffsetRefused),
            REG_XF_COMMIT if d != 1 => self.hit(Cp::CommitRefused),
            REG_XF_COMMIT => {
                if pre_o.busy == 0 {
                    self.hit(Cp::CommitIdle);
                }
                if pre.state == ProbeState::Scan {
                    self.hit(Cp::CommitScanning);
                }
                let x = post.xf;
                if x.m != [XF_ONE, 0, 0, XF_ONE] {
                    self.hit(Cp::CommitNonIdentity);
                }
                if x.m[0] != x.m[3] || x.m[1] != -x.m[2] {
                    self.hit(Cp::CommitGeneral);
                }
                if (x.centre.0 >> 14) as i32 != x.offset.0 as i32 && (x.centre.1 >> 14) as i32 != x.offset.1 as i32 {
                    self.hit(Cp::CommitCentreNeOffset);
                }
            }
            0xB..=0xC => self.hit(Cp::ReservedAddr),
            REG_REF_CFG => {
                if pre_o.busy != 0 {
                    self.hit(Cp::RefCfgRefusedBusy);
                } else if d >> 19 != 0 {
                    self.hit(Cp::RefCfgRefusedRange);
                } else {
                    let en = d & 1 != 0;
                    if en {
                        self.hit(Cp::RefCfgEnable);
                    } else if self.refu.en {
                        self.hit(Cp::RefCfgDisable);
                    }
                    self.refu.en = en;
                    self.refu.h = ((d >> 1) & 0xf) as u8;
                    self.refu.b = ((d >> 5) & 0x3fff) as u16;
                }
            }
            REG_REF_TADDR => {
                if pre_o.busy != 0 {
                    self.hit(Cp::RefTaddrRefusedBusy);
                } else if d >= REF_TEMPLATE_LEN as u32 {
                    self.hit(Cp::RefTaddrRefusedRange);
                } else {
                    self.hit(Cp::RefTaddrAccepted);
                    self.refu.taddr = d as u8;
                }
            }
            REG_REF_TDATA => {
                if pre_o.busy != 0 {
                    self.hit(Cp::RefTdataRefusedBusy);
                } else {
                    self.hit(Cp::RefTdataIdle);
                    if self.refu.taddr == 255 {
                        self.hit(Cp::RefTdataWrap);
                    }
                    self.refu.f[self.refu.taddr as usize] = d as u16 as i16;
                    self.refu.taddr = self.refu.taddr.wrapping_add(1);
                    self.refu.written = true;
                }
            }
            _ => {}
        }
    }

    fn sample_streams(&mut self, i: &Inputs, pre_o: &Outputs, post_o: &Outputs, pre: &Probe, post: &Probe) {
        let (_, res_depth, pix_depth) = pre.depths;
        let res_pop = pre_o.res_valid != 0 && i.res_ready != 0;
        if pre_o.res_valid != 0 && i.res_ready == 0 {
            self.hit(Cp::ResBackpressure);
        }
        if post.res_len == res_depth {
            self.hit(Cp::ResFull);
        }
        if pre_o.res_valid != 0 && post_o.res_valid == 0 {
            self.hit(Cp::ResDrained);
        }
        if pre.record_due && res_pop {
            self.hit(Cp::ResPushPop);
        }
        if res_pop {
            for (bit, p) in [(RFLAG_SAT, Cp::RecSat), (RFLAG_PIXDROP, Cp::RecPixdrop), (RFLAG_RAIL, Cp::RecRail)] {
                if pre_o.res_flags & bit != 0 {
                    self.hit(p);
                }
            }
            if pre_o.res_flags & RFLAG_XFSAT != 0 {
                self.hit(Cp::RecXfsat);
            }
            self.sample_refine_record(pre_o);
        }
        let pix_pop = pre_o.pix_valid != 0 && i.pix_ready != 0;
        if pre_o.pix_valid != 0 && i.pix_ready == 0 {
            self.hit(Cp::PixBackpressure);
        }
        if post.pix_len == pix_depth {
            self.hit(Cp::PixFull);
        }
        if pre_o.pix_valid != 0 && post_o.pix_valid == 0 {
            self.hit(Cp::PixDrained);
        }
        if pre.pixel_due && pix_pop {
            self.hit(if pre.pix_len < pix_depth { Cp::PixPushPop } else { Cp::PixDropWhilePop });
        }
        if pre.captures_next {
            if i.adc == 0 {
                self.hit(Cp::RailLow);
            }
            if i.adc == CODE_MAX {
                self.hit(Cp::RailHigh);
            }
        }
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "functional coverage: {} of {} cover points hit ({:.1} %)",
            self.hit,
            self.cover_points,
            100.0 * self.hit as f64 / self.cover_points as f64
        )?;
        if !self.missed.is_empty() {
            writeln!(f, "missed: {}", self.missed.join(", "))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_cite_a_section() {
        let mut names: Vec<_> = POINTS.iter().map(|p| p.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), POINTS.len(), "duplicate cover point name");
        for p in POINTS {
            assert!(
                p.spec.split(", ").all(|s| s.parse::<u32>().is_ok_and(|n| (1..=14).contains(&n))),
                "{}: SPEC section list `{}`",
                p.name,
                p.spec
            );
        }
    }

    use crate::lockstep::RunInfo;
    use crate::source::SequenceSource;
    use crate::Cosim;
    use scan_iface::enc28;

    /// Run `tasks` on the golden model alone (the monitor reads the same probe either way) until idle.
    fn cover(tasks: &[HwTask]) -> Coverage {
        let mut c = Cosim::golden_only(SequenceSource::new(vec![5000, 3000]), RunInfo::default());
        let mut cov = Coverage::new();
        for t in tasks {
            c.drv.push_task(*t);
        }
        for _ in 0..10_000 {
            c.step_covered(&mut cov);
        }
        cov
    }

    fn task(x: u32, dx: i64, n: u16, avg: u8, settle: u16, cont: bool) -> HwTask {
        HwTask { x, y: 100 << 14, dx: enc28(dx), dy: 0, n, avg, settle, thresh: 0, id: 1, mode: MODE_TRACK, cont }
    }

    fn hit(c: &Coverage, name: &str) -> bool {
        c.count(name).expect("known point") > 0
    }

    #[test]
    fn one_plain_task_hits_its_points_and_nothing_else_of_the_engine() {
        let c = cover(&[task(1000 << 14, 1 << 14, 3, 0, 0, false)]);
        for p in ["engine.jump_from_idle", "engine.jump_settle_0", "engine.step", "engine.final_step", "task.n.2_16"] {
            assert!(hit(&c, p), "{p}");
        }
        assert_eq!(c.count("engine.step"), Some(2), "N = 3, A = 1: two sample steps");
        assert_eq!(c.count("engine.final_step"), Some(1));
        for p in ["engine.settle", "engine.back_to_back_jump", "engine.continue_after_finish", "err.sat.raised"] {
            assert!(!hit(&c, p), "{p}");
        }
    }

    #[test]
    fn connected_tasks_hit_back_to_back_and_continue() {
        let c = cover(&[
            task(1000 << 14, 1 << 14, 2, 0, 5, false),
            task(2000 << 14, 1 << 14, 2, 0, 0, false),
            task(0, 1 << 14, 2, 0, 0, true),
        ]);
        assert_eq!(c.count("engine.settle"), Some(1));
        assert_eq!(c.count("engine.back_to_back_jump"), Some(1));
        assert_eq!(c.count("engine.continue_after_finish"), Some(1));
        assert_eq!(c.count("engine.final_step"), Some(1), "only the last task's final step is taken");
    }

    #[test]
    fn saturation_is_placed_by_axis_direction_and_sample() {
        // x from 0.5 LSB down 1 LSB per sample, N = 2, A = 4: every step saturates, onto samples 1, 2 (middle),
        // 3 (last), 4, 5, 6 (the next pixel's first three: middle), 7 (last), then the final step. y never moves.
        let c = cover(&[task(1 << 13, -(1 << 14), 2, 2, 0, false)]);
        assert_eq!(c.count("sat.x_low.middle_sample"), Some(5));
        assert_eq!(c.count("sat.x_low.last_sample"), Some(2));
        assert_eq!(c.count("sat.final_step"), Some(1));
        assert_eq!(c.count("cnt.sat.incremented"), Some(8), "one event per saturating step");
        assert_eq!(c.monitor_disagreements(), 0);
        for p in [
            "sat.x_high.last_sample",
            "sat.y_low.middle_sample",
            "sat.both_axes_one_step",
            "sat.continue_after_saturating_final_step",
        ] {
            assert!(!hit(&c, p), "{p}");
        }
    }

    #[test]
    fn invalid_tasks_are_told_apart() {
        let mut big = task(0, 0, 1, 0, 0, false);
        big.n = 20000;
        let mut avg = task(0, 0, 1, 0, 0, false);
        avg.avg = 15;
        let c = cover(&[task(0, 0, 0, 0, 0, false), big, avg]);
        assert_eq!(c.count("task.invalid.n_0"), Some(1));
        assert_eq!(c.count("task.invalid.n_over_16384"), Some(1));
        assert_eq!(c.count("task.invalid.avg_over_14"), Some(1));
        assert!(!hit(&c, "engine.jump_from_idle"), "an invalid task is not executed");
        assert_eq!(c.monitor_disagreements(), 0);
    }

    #[test]
    fn refinement_points_follow_the_registers() {
        // EN = 1, H = 2 (K = 5), B = 0, template never written (all 0): A = 8 is refined with every F_k = 0 (a
        // tie, k* = -2), A = 2 falls back; then EN = 0 and a bad REF_TADDR.
        let mut c = Cosim::golden_only(SequenceSource::new(vec![5000, 3000]), RunInfo::default());
        let mut cov = Coverage::new();
        let reg = |d: &mut crate::driver::Driver<SequenceSource>, addr: u8, data: u32| {
            let e = d.cycle();
            d.push_reg(crate::driver::RegWrite { at_cycle: e, addr, data });
        };
        reg(&mut c.drv, REG_REF_CFG, 1 | 2 << 1);
        for _ in 0..3 {
            c.step_covered(&mut cov);
        }
        c.drv.push_task(task(1000 << 14, 1 << 12, 3, 3, 0, false));
        c.drv.push_task(task(1000 << 14, 1 << 12, 3, 1, 0, false));
        for _ in 0..200 {
            c.step_covered(&mut cov);
        }
        reg(&mut c.drv, REG_REF_CFG, 0);
        reg(&mut c.drv, REG_REF_TADDR, 256);
        for _ in 0..5 {
            c.step_covered(&mut cov);
        }
        for (p, n) in [
            ("ref.cfg.enable", 1),
            ("ref.line.refined", 1),
            ("ref.line.a_below_k", 1),
            ("ref.kstar.tie", 1),
            ("ref.kstar.lowest", 1),
            ("ref.kstar.middle", 0),
            ("ref.record.not_refined_en", 1),
            ("ref.cfg.disable_after_enable", 1),
            ("ref.taddr.refused_over_255", 1),
            ("ref.line.disabled", 0),
        ] {
            assert_eq!(c_count(&cov, p), n, "{p}");
        }
        assert_eq!(cov.monitor_disagreements(), 0, "res_rok_o as the shadow predicts");
    }

    fn c_count(c: &Coverage, name: &str) -> u64 {
        c.count(name).expect("known point")
    }

    #[test]
    fn merge_and_set_count() {
        let mut a = Coverage::new();
        assert_eq!(a.summary().hit, 0);
        a.set_count("engine.step", 3).unwrap();
        assert!(a.set_count("no.such.point", 1).is_err());
        let mut b = Coverage::new();
        b.merge(&a);
        b.merge(&a);
        assert_eq!(b.count("engine.step"), Some(6));
        assert_eq!(b.summary().hit, 1);
        assert!(!b.missed().contains(&"engine.step"));
    }
}
