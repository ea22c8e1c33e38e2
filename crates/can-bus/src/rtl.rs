//! The Verilated RTL of `can_tx` behind [`CanNodeModel`], and [`Lockstep`]: RTL and golden model stepped with the
//! same inputs, every output compared every cycle.

use crate::node::{CanInputs, CanNodeModel, CanOutputs, Node};

// The Verilator runtime the model needs is linked from rtl-sim's library.
use rtl_sim as _;

extern "C" {
    fn can_rtl_in_size() -> usize;
    fn can_rtl_out_size() -> usize;
    fn can_rtl_new() -> *mut std::ffi::c_void;
    fn can_rtl_free(p: *mut std::ffi::c_void);
    fn can_rtl_step(p: *mut std::ffi::c_void, i: *const CanInputs, o: *mut CanOutputs);
}

/// The Verilated `can_tx`. Each instance owns its `VerilatedContext`.
pub struct RtlNode {
    p: *mut std::ffi::c_void,
}

// The model is only touched through &mut self.
unsafe impl Send for RtlNode {}

impl RtlNode {
    pub fn new() -> RtlNode {
        // SAFETY: size queries have no preconditions.
        unsafe {
            assert_eq!(can_rtl_in_size(), std::mem::size_of::<CanInputs>(), "CanInputs layout differs from the shim");
            assert_eq!(
                can_rtl_out_size(),
                std::mem::size_of::<CanOutputs>(),
                "CanOutputs layout differs from the shim"
            );
        }
        // SAFETY: returns a fresh heap model, freed in Drop.
        let p = unsafe { can_rtl_new() };
        assert!(!p.is_null());
        RtlNode { p }
    }
}

impl Default for RtlNode {
    fn default() -> Self {
        RtlNode::new()
    }
}

impl Drop for RtlNode {
    fn drop(&mut self) {
        // SAFETY: p came from can_rtl_new and is freed once.
        unsafe { can_rtl_free(self.p) }
    }
}

impl CanNodeModel for RtlNode {
    fn step(&mut self, i: &CanInputs) -> CanOutputs {
        let mut o = CanOutputs::default();
        // SAFETY: p is live; the structs are repr(C) and their sizes were checked against the shim.
        unsafe { can_rtl_step(self.p, i, &mut o) };
        o
    }
}

/// First difference between RTL and golden model.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    pub cycle: u64,
    pub inputs: CanInputs,
    pub rtl: CanOutputs,
    pub golden: CanOutputs,
}

/// RTL and golden model in lockstep; the RTL's outputs drive the bus. The first mismatch is kept (and stepping
/// goes on), so a caller checks `mismatch` at the end or after each step.
pub struct Lockstep {
    pub rtl: RtlNode,
    pub golden: Node,
    pub cycles: u64,
    pub mismatch: Option<Mismatch>,
}

impl Lockstep {
    pub fn new() -> Lockstep {
        Lockstep { rtl: RtlNode::new(), golden: Node::new(), cycles: 0, mismatch: None }
    }
}

impl Default for Lockstep {
    fn default() -> Self {
        Lockstep::new()
    }
}

impl CanNodeModel for Lockstep {
    fn step(&mut self, i: &CanInputs) -> CanOutputs {
        let r = self.rtl.step(i);
        let g = self.golden.step(i);
        if r != g && self.mismatch.is_none() {
            self.mismatch = Some(Mismatch { cycle: self.cycles, inputs: *i, rtl: r, golden: g });
        }
        self.cycles += 1;
        r
    }
}
