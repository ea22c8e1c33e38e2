//! Code generation: the Rust module and the C++ translation unit of one verilated model.

use std::fmt::Write as _;

use crate::header::{Dir, Port};
use crate::{EdgeEval, Error, TraceFormat, Verilated, Version};

const RUST_KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for", "if", "impl", "in",
    "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "self", "Self", "static", "struct", "super",
    "trait", "true", "type", "unsafe", "use", "where", "while", "async", "await", "dyn", "abstract", "become", "box",
    "do", "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen",
];

/// One field of a generated port struct.
pub(crate) struct Field<'a> {
    pub port: &'a Port,
    /// Rust field name (a raw identifier if it is a keyword).
    pub rust: String,
    /// Plain name (for docs, offset_of and the C field `p_<name>`).
    pub plain: String,
}

fn field_name(v: &Verilated, p: &Port) -> String {
    if !v.model.strip_suffixes {
        return p.name.clone();
    }
    for s in ["_io", "_i", "_o"] {
        if let Some(b) = p.name.strip_suffix(s) {
            if !b.is_empty() {
                return b.to_string();
            }
        }
    }
    p.name.clone()
}

/// The fields of `Inputs` (inputs = true: inputs and inouts but the clock) or `Outputs` (outputs and inouts):
/// by storage size, largest first, then in Verilator's port order.
pub(crate) fn fields(v: &Verilated, inputs: bool) -> Vec<Field<'_>> {
    let mut f: Vec<Field> = v
        .ports
        .iter()
        .filter(|p| if inputs { p.dir != Dir::Out && p.name != v.clock } else { p.dir != Dir::In })
        .map(|p| {
            let plain = field_name(v, p);
            let rust = if RUST_KEYWORDS.contains(&plain.as_str()) { format!("r#{plain}") } else { plain.clone() };
            Field { port: p, rust, plain }
        })
        .collect();
    f.sort_by_key(|x| std::cmp::Reverse(x.port.bytes()));
    f
}

/// Padding bytes at the end of a struct of these fields.
pub(crate) fn padding(f: &[Field]) -> u32 {
    let size: u32 = f.iter().map(|x| x.port.bytes()).sum();
    let align = f.iter().map(|x| x.port.bytes()).max().unwrap_or(1);
    (align - size % align) % align
}

pub(crate) fn check_names(v: &Verilated) -> Result<(), Error> {
    for inputs in [true, false] {
        let f = fields(v, inputs);
        let mut seen = std::collections::HashMap::new();
        for x in &f {
            if x.plain == "_pad" {
                return Err(Error::Name {
                    top: v.model.top.clone(),
                    msg: format!("port `{}` maps to the reserved field `_pad`", x.port.name),
                });
            }
            if let Some(other) = seen.insert(x.plain.clone(), x.port.name.clone()) {
                return Err(Error::Name {
                    top: v.model.top.clone(),
                    msg: format!(
                        "ports `{other}` and `{}` both map to field `{}` (drop Model::strip_port_suffixes)",
                        x.port.name, x.plain
                    ),
                });
            }
        }
    }
    if let Some(c) = &v.model.checksum {
        for n in c {
            if !v.ports.iter().any(|p| &p.name == n && p.dir != Dir::In) {
                return Err(Error::Config {
                    model: v.model.name.clone(),
                    field: "checksum_ports",
                    msg: format!("`{n}` is not an output port of `{}`", v.model.top),
                });
            }
        }
    }
    Ok(())
}

fn dir_str(d: Dir) -> &'static str {
    match d {
        Dir::In => "input",
        Dir::Out => "output",
        Dir::InOut => "inout",
    }
}

fn rust_struct(out: &mut String, name: &str, doc: &str, f: &[Field]) {
    writeln!(out, "/// {doc}").unwrap();
    writeln!(out, "#[repr(C)]\n#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]\npub struct {name} {{")
        .unwrap();
    for x in f {
        let p = x.port;
        writeln!(out, "    /// `{}` [{}:{}], {}.", p.name, p.lsb + p.width - 1, p.lsb, dir_str(p.dir)).unwrap();
        writeln!(out, "    pub {}: {},", x.rust, p.rust_type()).unwrap();
    }
    let pad = padding(f);
    if pad > 0 {
        writeln!(out, "    pub _pad: [u8; {pad}],").unwrap();
    }
    writeln!(out, "}}\n").unwrap();
}

fn layout_macro(out: &mut String, mac: &str, ours: &str, f: &[Field]) {
    writeln!(
        out,
        "/// Compile-time check that `$theirs` has exactly the fields (names, types, offsets) and size of `$ours`\n\
         /// (this module's `{ours}`): `{mac}!(other::{ours}, this_module::{ours});`.\n\
         #[allow(unused_macros)]\nmacro_rules! {mac} {{\n    ($($theirs:ident)::+, $($ours:ident)::+) => {{\n        const _: () = {{\n            \
         assert!(::core::mem::size_of::<$($theirs)::+>() == ::core::mem::size_of::<$($ours)::+>(), \"{ours}: size differs from the RTL's\");\n            \
         assert!(::core::mem::align_of::<$($theirs)::+>() == ::core::mem::align_of::<$($ours)::+>(), \"{ours}: alignment differs from the RTL's\");"
    )
    .unwrap();
    let mut names: Vec<String> = f.iter().map(|x| x.rust.clone()).collect();
    if padding(f) > 0 {
        names.push("_pad".into());
    }
    for n in &names {
        writeln!(
            out,
            "            assert!(::core::mem::offset_of!($($theirs)::+, {n}) == ::core::mem::offset_of!($($ours)::+, {n}), \"{ours}.{n}: offset differs from the RTL's\");"
        )
        .unwrap();
    }
    let init = |src: &str| names.iter().map(|n| format!("{n}: {src}.{n}")).collect::<Vec<_>>().join(", ");
    writeln!(
        out,
        "        }};\n        #[allow(dead_code)]\n        const _: fn(&$($theirs)::+) -> $($ours)::+ = |a| $($ours)::+ {{ {} }};\n        \
         #[allow(dead_code)]\n        const _: fn(&$($ours)::+) -> $($theirs)::+ = |a| $($theirs)::+ {{ {} }};\n    }};\n}}\n#[allow(unused_imports)]\npub(crate) use {mac};\n",
        init("a"),
        init("a")
    )
    .unwrap();
}

/// The generated Rust module of one model.
pub(crate) fn rust_module(v: &Verilated, tf: TraceFormat, version: Version) -> String {
    let m = &v.model;
    let fi = fields(v, true);
    let fo = fields(v, false);
    let mut s = String::new();
    writeln!(
        s,
        "// Generated by vl-bind from Verilog top `{}` (model `{}`, Verilator {version}). Do not edit.\n",
        m.top, m.name
    )
    .unwrap();
    rust_struct(
        &mut s,
        "Inputs",
        &format!("Inputs of `{}` at one clock edge (every input but the clock `{}`).", m.top, v.clock),
        &fi,
    );
    rust_struct(&mut s, "Outputs", &format!("Outputs of `{}` after one clock edge.", m.top), &fo);
    layout_macro(&mut s, "assert_inputs_layout", "Inputs", &fi);
    layout_macro(&mut s, "assert_outputs_layout", "Outputs", &fo);
    let reset_field = fi.iter().find(|x| x.port.name == v.reset).map(|x| x.rust.clone()).expect("reset is an input");
    let (on, off) = if v.reset_active_low { (0, 1) } else { (1, 0) };
    writeln!(
        s,
        "impl Inputs {{\n    /// Assert (`true`) or release the reset `{}` (active {}).\n    pub fn set_reset(&mut self, asserted: bool) {{\n        self.{reset_field} = if asserted {{ {on} }} else {{ {off} }};\n    }}\n}}\n",
        v.reset,
        if v.reset_active_low { "low" } else { "high" }
    )
    .unwrap();
    writeln!(
        s,
        "/// A port of the model: Verilog name, field name, width in bits.\n#[derive(Clone, Copy, Debug, PartialEq, Eq)]\npub struct PortInfo {{\n    pub name: &'static str,\n    pub field: &'static str,\n    pub width: u32,\n}}\n"
    )
    .unwrap();
    for (c, f) in [("INPUT_PORTS", &fi), ("OUTPUT_PORTS", &fo)] {
        writeln!(s, "/// Ports in field order.\npub const {c}: &[PortInfo] = &[").unwrap();
        for x in f.iter() {
            writeln!(s, "    PortInfo {{ name: {:?}, field: {:?}, width: {} }},", x.port.name, x.plain, x.port.width)
                .unwrap();
        }
        writeln!(s, "];\n").unwrap();
    }
    let traced = m.traced;
    writeln!(
        s,
        "pub const TOP: &str = {:?};\npub const CLOCK: &str = {:?};\npub const RESET: &str = {:?};\npub const RESET_ACTIVE_LOW: bool = {};\n\
         /// Built with tracing (`trace_to` works).\npub const TRACED: bool = {traced};\n/// \"VCD\" or \"FST\" (traced models), \"\" otherwise.\npub const TRACE_FORMAT: &str = {:?};\n\
         pub const COVERAGE: bool = {};\npub const PERIOD_NS: u64 = {};\npub const VERILATOR_VERSION: &str = \"{version}\";\n\
         /// Evaluations per clock edge of `step` (1: the one-eval edge, see vl_bind::edge; 2: the clock low, then high).\n\
         pub const EDGE_EVALS: u32 = {};\n/// Why the edge has that many evaluations.\npub const EDGE: &str = {:?};\n",
        m.top,
        v.clock,
        v.reset,
        v.reset_active_low,
        if !traced {
            ""
        } else if tf == TraceFormat::Fst {
            "FST"
        } else {
            "VCD"
        },
        m.coverage,
        m.period_ns,
        v.edge.evals(),
        v.edge.describe()
    )
    .unwrap();
    let n = &m.name;
    writeln!(
        s,
        r#"/// The C functions of the shim (all take pointers from `new`; none is thread-safe on one instance).
pub mod ffi {{
    use super::{{Inputs, Outputs}};
    use std::os::raw::c_char;

    #[repr(C)]
    pub struct Raw {{
        _private: [u8; 0],
    }}

    extern "C" {{
        /// A fresh instance with its own context: `rand_reset` 0 zeros, 1 ones, 2 random from `seed` (>= 1).
        #[link_name = "{n}_new"]
        pub fn new(rand_reset: i32, seed: i32) -> *mut Raw;
        /// `final`, close the trace, destroy.
        #[link_name = "{n}_free"]
        pub fn free(c: *mut Raw);
        /// One rising clock edge; returns 1 if a `$stop` was executed during it.
        #[link_name = "{n}_step"]
        pub fn step(c: *mut Raw, i: *const Inputs, o: *mut Outputs) -> i32;
        /// Up to `n` edges, `i[k]` in, `o[k]` out, in one call; stops after the first edge with a `$stop`
        /// (`*fired` = 1 then, else 0). Returns the edges applied.
        #[link_name = "{n}_step_batch"]
        pub fn step_batch(c: *mut Raw, i: *const Inputs, n: usize, o: *mut Outputs, fired: *mut i32) -> usize;
        /// Apply inputs and evaluate without a clock edge (combinational paths).
        #[link_name = "{n}_eval"]
        pub fn eval(c: *mut Raw, i: *const Inputs, o: *mut Outputs);
        #[link_name = "{n}_outputs"]
        pub fn outputs(c: *const Raw, o: *mut Outputs);
        /// Open a trace file (traced models; -2 if not traced, -1 if it cannot be opened, 0 ok).
        #[link_name = "{n}_trace_open"]
        pub fn trace_open(c: *mut Raw, path: *const c_char) -> i32;
        #[link_name = "{n}_trace_close"]
        pub fn trace_close(c: *mut Raw);
        /// `$stop` count; the first one's message (NUL-terminated, `cap` bytes) and edge.
        #[link_name = "{n}_violations"]
        pub fn violations(c: *const Raw, msg: *mut c_char, cap: usize, cycle: *mut u64) -> u64;
        /// Write line/toggle coverage (coverage models; -1 otherwise).
        #[link_name = "{n}_coverage_write"]
        pub fn coverage_write(c: *mut Raw, path: *const c_char) -> i32;
        /// Replay `n` inputs, wrapping, for `cycles` edges in C++; returns a checksum of the outputs. `evals` 1:
        /// the step's edge ([`super::EDGE_EVALS`] evals); 2: two evals per edge whatever the design.
        #[link_name = "{n}_plain_loop"]
        pub fn plain_loop(c: *mut Raw, trace: *const Inputs, n: usize, cycles: u64, evals: i32) -> u64;
        /// sizeof of the C structs.
        #[link_name = "{n}_sizes"]
        pub fn sizes(i: *mut usize, o: *mut usize);
        /// ns at the start of the next edge.
        #[link_name = "{n}_time"]
        pub fn time(c: *const Raw) -> u64;
        /// 1 once the design executed `$finish`.
        #[link_name = "{n}_finished"]
        pub fn finished(c: *const Raw) -> i32;
    }}
}}

/// A `$stop` the design executed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Stop {{
    /// Edge of the first one (0 = the first step).
    pub cycle: u64,
    /// Its message: the last matching `$display` line and the `$stop` location.
    pub message: String,
    /// How many so far.
    pub count: u64,
}}

/// One instance of the model with its own `VerilatedContext`.
pub struct Model {{
    raw: std::ptr::NonNull<ffi::Raw>,
    last: Outputs,
    cycles: u64,
}}

// SAFETY: the instance and its context are owned by this value and only touched through it; Verilator 5 keeps
// no per-model global mutable state outside the context.
unsafe impl Send for Model {{}}

impl Model {{
    /// Registers without reset start at 0.
    pub fn new() -> Result<Model, String> {{
        Model::with_rand_reset(0, 1)
    }}

    /// `rand_reset`: 0 zeros, 1 ones, 2 random from `seed` (1 ..= 2^31 - 1); matters with `--x-initial unique`.
    pub fn with_rand_reset(rand_reset: i32, seed: i32) -> Result<Model, String> {{
        if !(0..=2).contains(&rand_reset) {{
            return Err(format!("{n}: rand_reset {{rand_reset}} out of range, allowed 0 ..= 2"));
        }}
        if seed < 1 {{
            return Err(format!("{n}: seed {{seed}} out of range, allowed 1 ..= 2147483647"));
        }}
        let (mut si, mut so) = (0usize, 0usize);
        // SAFETY: plain C functions; a null return is handled.
        unsafe {{ ffi::sizes(&mut si, &mut so) }};
        if si != std::mem::size_of::<Inputs>() || so != std::mem::size_of::<Outputs>() {{
            return Err(format!("{n}: C and Rust struct sizes differ (inputs {{si}}, outputs {{so}}): stale build"));
        }}
        let raw = std::ptr::NonNull::new(unsafe {{ ffi::new(rand_reset, seed) }}).ok_or_else(|| "{n}: construction failed".to_string())?;
        let mut m = Model {{ raw, last: Outputs::default(), cycles: 0 }};
        // SAFETY: raw valid.
        unsafe {{ ffi::outputs(m.raw.as_ptr(), &mut m.last) }};
        Ok(m)
    }}

    /// One rising edge of `CLOCK` with these inputs; the outputs after it.
    #[inline]
    pub fn step(&mut self, i: &Inputs) -> &Outputs {{
        // SAFETY: raw valid, pointers to live structs of the C layout (checked at construction).
        unsafe {{ ffi::step(self.raw.as_ptr(), i, &mut self.last) }};
        self.cycles += 1;
        &self.last
    }}

    /// One edge per element of `inputs` (at most `outputs.len()`), outputs into `outputs`, in one call into
    /// the shim; stops after an edge that executes a `$stop` ([`Model::stop`]). Returns the edges applied.
    pub fn step_batch(&mut self, inputs: &[Inputs], outputs: &mut [Outputs]) -> usize {{
        let n = inputs.len().min(outputs.len());
        if n == 0 {{
            return 0;
        }}
        let mut fired = 0;
        // SAFETY: raw valid; both slices are live and hold at least n elements.
        let done = unsafe {{ ffi::step_batch(self.raw.as_ptr(), inputs.as_ptr(), n, outputs.as_mut_ptr(), &mut fired) }};
        self.cycles += done as u64;
        self.last = outputs[done - 1];
        done
    }}

    /// `n` edges with the same inputs.
    pub fn step_n(&mut self, i: &Inputs, n: u64) -> &Outputs {{
        for _ in 0..n {{
            self.step(i);
        }}
        &self.last
    }}

    /// Apply inputs and evaluate without a clock edge.
    pub fn eval(&mut self, i: &Inputs) -> &Outputs {{
        // SAFETY: as in step.
        unsafe {{ ffi::eval(self.raw.as_ptr(), i, &mut self.last) }};
        &self.last
    }}

    pub fn outputs(&self) -> &Outputs {{
        &self.last
    }}

    /// Edges applied so far.
    pub fn cycles(&self) -> u64 {{
        self.cycles
    }}

    /// Trace every signal from now on (traced models; `PERIOD_NS` per edge, 1 ns timescale).
    pub fn trace_to(&mut self, path: &std::path::Path) -> Result<(), String> {{
        if !TRACED {{
            return Err(format!("{n}: built without tracing (Model::traced(true) in build.rs)"));
        }}
        let s = path.to_string_lossy().to_string();
        let c = std::ffi::CString::new(s.clone()).map_err(|_| format!("{n}: bad trace path {{s}}"))?;
        // SAFETY: raw valid, c NUL-terminated and alive during the call.
        match unsafe {{ ffi::trace_open(self.raw.as_ptr(), c.as_ptr()) }} {{
            0 => Ok(()),
            _ => Err(format!("{n}: cannot open trace file {{s}}")),
        }}
    }}

    pub fn trace_close(&mut self) {{
        // SAFETY: raw valid.
        unsafe {{ ffi::trace_close(self.raw.as_ptr()) }}
    }}

    /// The first `$stop` so far, if any.
    pub fn stop(&self) -> Option<Stop> {{
        let mut buf = vec![0u8; 1024];
        let mut cycle = 0u64;
        // SAFETY: raw valid; buf has the capacity passed.
        let count = unsafe {{ ffi::violations(self.raw.as_ptr(), buf.as_mut_ptr() as *mut std::os::raw::c_char, buf.len(), &mut cycle) }};
        if count == 0 {{
            return None;
        }}
        let message = std::ffi::CStr::from_bytes_until_nul(&buf).map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        Some(Stop {{ cycle, message, count }})
    }}

    /// Whether the design executed `$finish`.
    pub fn finished(&self) -> bool {{
        // SAFETY: raw valid.
        unsafe {{ ffi::finished(self.raw.as_ptr()) != 0 }}
    }}

    /// Replay `trace` (wrapping) for `cycles` edges in a C++ loop, with the step's edge; a checksum of the
    /// outputs.
    pub fn plain_loop(&mut self, trace: &[Inputs], cycles: u64) -> u64 {{
        self.plain_loop_evals(trace, cycles, EDGE_EVALS)
    }}

    /// As [`Model::plain_loop`] with `evals` (1 or 2) evaluations per edge: 2 is the portable edge whatever
    /// the design; 1 is the step's edge (which is two evals unless [`EDGE_EVALS`] is 1).
    pub fn plain_loop_evals(&mut self, trace: &[Inputs], cycles: u64, evals: u32) -> u64 {{
        assert!(!trace.is_empty(), "plain_loop needs a non-empty trace");
        assert!(evals == 1 || evals == 2, "plain_loop_evals: evals is 1 or 2, not {{evals}}");
        // SAFETY: raw valid; the slice is live.
        let sum = unsafe {{ ffi::plain_loop(self.raw.as_ptr(), trace.as_ptr(), trace.len(), cycles, evals as i32) }};
        self.cycles += cycles;
        // SAFETY: raw valid.
        unsafe {{ ffi::outputs(self.raw.as_ptr(), &mut self.last) }};
        sum
    }}

    pub fn as_raw(&mut self) -> *mut ffi::Raw {{
        self.raw.as_ptr()
    }}
}}

impl Drop for Model {{
    fn drop(&mut self) {{
        // SAFETY: raw came from ffi::new and is freed once.
        unsafe {{ ffi::free(self.raw.as_ptr()) }}
    }}
}}
"#
    )
    .unwrap();
    // Every top-level item may go unused in the crate including this file.
    let mut t = String::with_capacity(s.len() + 1024);
    for l in s.lines() {
        if ["pub const ", "pub struct ", "pub mod ", "impl ", "unsafe impl "].iter().any(|k| l.starts_with(k)) {
            t.push_str("#[allow(dead_code)]\n");
        }
        t.push_str(l);
        t.push('\n');
    }
    t
}

/// The C++ unity file of one model: the generated sources, the shim.
pub(crate) fn cpp_unit(v: &Verilated, tf: TraceFormat) -> Result<String, Error> {
    let m = &v.model;
    let n = &m.name;
    let p = &v.prefix;
    let fi = fields(v, true);
    let fo = fields(v, false);
    let mut s = String::new();
    writeln!(s, "// Generated by vl-bind: model `{n}` of top `{}`, one translation unit. Do not edit.", m.top).unwrap();
    let mut gen: Vec<_> = std::fs::read_dir(&v.mdir)
        .map_err(|e| Error::Io(format!("cannot list {}: {e}", v.mdir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|x| x.extension().is_some_and(|e| e == "cpp"))
        .collect();
    gen.sort();
    for g in &gen {
        writeln!(s, "#include \"{}\"", g.display()).unwrap();
    }
    writeln!(s, "#include \"{}\"", v.mdir.join(format!("{p}.h")).display()).unwrap();
    writeln!(s, "#include \"vlbind_runtime.h\"").unwrap();
    let traced = m.traced;
    let trace_t = if tf == TraceFormat::Fst { "VerilatedFstC" } else { "VerilatedVcdC" };
    if traced {
        writeln!(s, "#include \"{}\"", if tf == TraceFormat::Fst { "verilated_fst_c.h" } else { "verilated_vcd_c.h" })
            .unwrap();
    }
    if m.coverage {
        writeln!(s, "#include \"verilated_cov.h\"").unwrap();
    }
    let cstruct = |s: &mut String, name: &str, f: &[Field]| {
        writeln!(s, "struct {name} {{").unwrap();
        for x in f {
            writeln!(s, "    {} p_{};", x.port.c_type(), x.plain).unwrap();
        }
        let pad = padding(f);
        if pad > 0 {
            writeln!(s, "    uint8_t pad_[{pad}];").unwrap();
        }
        writeln!(s, "}};").unwrap();
    };
    writeln!(s, "\nextern \"C\" {{").unwrap();
    cstruct(&mut s, &format!("{n}_in"), &fi);
    cstruct(&mut s, &format!("{n}_out"), &fo);
    writeln!(s, "}}\n\nnamespace {{\n").unwrap();
    writeln!(s, "struct Inst_{n} : VlbInst {{\n    std::unique_ptr<{p}> top;").unwrap();
    if traced {
        writeln!(s, "    std::unique_ptr<{trace_t}> trace;").unwrap();
    }
    writeln!(s, "}};\n").unwrap();
    // Ports are read and written in the model's root struct (`rootp`, public in every Verilator 5 model) rather
    // than through the model class's port references: one pointer load per call instead of one per port.
    writeln!(s, "inline void apply_{n}({p}* t, const {n}_in* in) {{\n    auto* const r = t->rootp;").unwrap();
    for x in &fi {
        let mask = x.port.mask();
        let full = x.port.bytes() * 8 == x.port.width;
        if full {
            writeln!(s, "    r->{} = in->p_{};", x.port.name, x.plain).unwrap();
        } else {
            writeln!(s, "    r->{} = in->p_{} & 0x{mask:X}ull;", x.port.name, x.plain).unwrap();
        }
    }
    writeln!(s, "}}\n\ninline void collect_{n}(const {p}* t, {n}_out* o) {{\n    const auto* const r = t->rootp;")
        .unwrap();
    for x in &fo {
        writeln!(s, "    o->p_{} = r->{};", x.plain, x.port.name).unwrap();
    }
    writeln!(s, "}}\n").unwrap();
    let half = m.period_ns / 2;
    let clk = &v.clock;
    // The two-eval edge: inputs settle with the clock low, then it rises. Every model has it (the plain loop's
    // reference); it is the step's edge unless the one-eval edge applies (crate::edge).
    writeln!(
        s,
        "// One rising edge, two evals: inputs settle with the clock low, then it rises. Traced: both half cycles dumped.\n\
         inline void edge2_{n}(Inst_{n}* c) {{\n    {p}* t = c->top.get();\n    t->rootp->{clk} = 0;\n    t->eval();"
    )
    .unwrap();
    if traced {
        writeln!(s, "    if (c->trace) c->trace->dump(c->time);").unwrap();
    }
    writeln!(s, "    t->rootp->{clk} = 1;\n    c->ctx->time((c->time + {half}) * c->tscale);\n    t->eval();").unwrap();
    if traced {
        writeln!(s, "    if (c->trace) c->trace->dump(c->time + {half});").unwrap();
    }
    writeln!(s, "    c->time += {};\n}}\n", m.period_ns).unwrap();
    let checksum: Vec<&Field> = match &m.checksum {
        Some(names) => names.iter().filter_map(|nm| fo.iter().find(|x| &x.port.name == nm)).collect(),
        None => fo.iter().collect(),
    };
    let sum_expr = if checksum.is_empty() {
        "0".to_string()
    } else {
        checksum.iter().map(|x| format!("uint64_t(o.p_{})", x.plain)).collect::<Vec<_>>().join(" + ")
    };
    // The model's rising edge without time or trace bookkeeping: rise2 always two evals (the plain loop's
    // reference), rise the step's edge (one eval where crate::edge allows it).
    writeln!(
        s,
        "inline void rise2_{n}({p}* t) {{\n    t->rootp->{clk} = 0;\n    t->eval();\n    t->rootp->{clk} = 1;\n    t->eval();\n}}\n"
    )
    .unwrap();
    match &v.edge {
        EdgeEval::One { prev } => {
            writeln!(
                s,
                "// The step's edge, {}.\ninline void rise_{n}({p}* t) {{\n    t->rootp->{prev} = 0;\n    \
                 t->rootp->{clk} = 1;\n    t->eval();\n}}\n",
                v.edge.describe()
            )
            .unwrap();
            writeln!(
                s,
                "inline void edge_{n}(Inst_{n}* c) {{\n    c->ctx->time((c->time + {half}) * c->tscale);\n    \
                 rise_{n}(c->top.get());\n    c->time += {};\n}}\n",
                m.period_ns
            )
            .unwrap()
        }
        EdgeEval::Two { why } => writeln!(
            s,
            "// The step's edge: {why}.\ninline void rise_{n}({p}* t) {{ rise2_{n}(t); }}\n\
             inline void edge_{n}(Inst_{n}* c) {{ edge2_{n}(c); }}\n"
        )
        .unwrap(),
    }
    // The plain loop's body, once: `rise` is a lambda, so each edge gets its own inlined instantiation.
    writeln!(
        s,
        "template <typename Rise>\ninline uint64_t plain_{n}({p}* t, const {n}_in* tr, size_t n_in, uint64_t cycles, Rise rise) {{\n    \
         uint64_t sum = 0;\n    size_t k = 0;\n    {n}_out o;\n    for (uint64_t i = 0; i < cycles; ++i) {{\n        \
         apply_{n}(t, &tr[k]);\n        rise(t);\n        collect_{n}(t, &o);\n        sum = sum * 31u + {sum_expr};\n        \
         if (++k == n_in) k = 0;\n    }}\n    return sum;\n}}\n"
    )
    .unwrap();
    writeln!(s, "}}  // namespace\n").unwrap();

    writeln!(
        s,
        r#"extern "C" {{

VLB_EXPORT void {n}_sizes(size_t* i, size_t* o) {{
    *i = sizeof({n}_in);
    *o = sizeof({n}_out);
}}

VLB_EXPORT Inst_{n}* {n}_new(int rand_reset, int seed) {{
    std::lock_guard<std::mutex> lock(vlb_construct_mutex());
    VerilatedContext* ctx = new VerilatedContext;
    ctx->traceEverOn({traced});
    ctx->fatalOnError(false);
    ctx->randReset(rand_reset);
    ctx->randSeed(seed);
    vlb_thread_context(ctx);
    Inst_{n}* c = new Inst_{n};
    c->ctx.reset(ctx);
    c->stop_prefix = "{prefix}";
    c->top.reset(new {p}{{ctx, "{top}"}});
    c->tscale = vlb_time_scale(ctx);
    c->top->{clk} = 0;
    vlb_enter(c);
    c->top->eval();
    return c;
}}

VLB_EXPORT void {n}_free(Inst_{n}* c) {{
    if (!c) return;
    // The destructor unregisters scopes from the thread's context: make it this instance's.
    vlb_thread_context(c->ctx.get());
{close_trace}    vlb_enter(c);
    c->top->final();
    vlb_current = nullptr;
    vlb_current_id = 0;
    c->top.reset();
    delete c;
}}

VLB_EXPORT int {n}_step(Inst_{n}* c, const {n}_in* in, {n}_out* out) {{
    const uint64_t before = c->stops;
    vlb_enter(c);
    apply_{n}(c->top.get(), in);
    edge_{n}(c);
    ++c->cycles;
    collect_{n}(c->top.get(), out);
    return c->stops != before;
}}

// Up to `n` edges, inputs ins[k], outputs into outs[k]; stops after the first edge that executes a `$stop`
// (then *fired = 1, else 0). Returns the number of edges applied.
VLB_EXPORT size_t {n}_step_batch(Inst_{n}* c, const {n}_in* ins, size_t n, {n}_out* outs, int* fired) {{
    const uint64_t before = c->stops;
    vlb_enter(c);
    {p}* t = c->top.get();
    *fired = 0;
    for (size_t k = 0; k < n; ++k) {{
        apply_{n}(t, &ins[k]);
        edge_{n}(c);
        ++c->cycles;
        collect_{n}(t, &outs[k]);
        if (VL_UNLIKELY(c->stops != before)) {{
            *fired = 1;
            return k + 1;
        }}
    }}
    return n;
}}

VLB_EXPORT void {n}_eval(Inst_{n}* c, const {n}_in* in, {n}_out* out) {{
    vlb_enter(c);
    apply_{n}(c->top.get(), in);
    c->top->eval();
    collect_{n}(c->top.get(), out);
}}

VLB_EXPORT void {n}_outputs(const Inst_{n}* c, {n}_out* out) {{ collect_{n}(c->top.get(), out); }}

VLB_EXPORT int {n}_trace_open(Inst_{n}* c, const char* path) {{
{trace_open}
}}

VLB_EXPORT void {n}_trace_close(Inst_{n}* c) {{
{trace_close}
}}

VLB_EXPORT uint64_t {n}_violations(const Inst_{n}* c, char* msg, size_t cap, uint64_t* cycle) {{
    return vlb_violations(c, msg, cap, cycle);
}}

VLB_EXPORT int {n}_coverage_write(Inst_{n}* c, const char* path) {{
{coverage_write}
}}

VLB_EXPORT uint64_t {n}_time(const Inst_{n}* c) {{ return c->time; }}

VLB_EXPORT int {n}_finished(const Inst_{n}* c) {{ return c->ctx->gotFinish() ? 1 : 0; }}

// A plain C++ main loop over the model (no tracing, no hooks per edge): replay `n_in` inputs, wrapping, for
// `cycles` edges, folding outputs into a checksum so that nothing is optimised away.
// `evals` 1: the step's edge (one eval where the design allows it, see EDGE_EVALS); 2: always two evals.
VLB_EXPORT uint64_t {n}_plain_loop(Inst_{n}* c, const {n}_in* tr, size_t n_in, uint64_t cycles, int evals) {{
    {p}* t = c->top.get();
    vlb_enter(c);
    const uint64_t sum = evals == 2 ? plain_{n}(t, tr, n_in, cycles, []({p}* m) {{ rise2_{n}(m); }})
                                    : plain_{n}(t, tr, n_in, cycles, []({p}* m) {{ rise_{n}(m); }});
    c->cycles += cycles;
    c->time += cycles * {period};
    return sum;
}}

}}
"#,
        traced = if traced { "true" } else { "false" },
        prefix = m.stop_prefix,
        top = m.top,
        period = m.period_ns,
        close_trace = if traced { "    if (c->trace) c->trace->close();\n" } else { "" },
        trace_open = if traced {
            format!(
                "    if (c->trace) c->trace->close();\n    vlb_thread_context(c->ctx.get());\n    c->trace.reset(new {trace_t});\n    \
                 c->top->trace(c->trace.get(), 99);\n    c->trace->set_time_unit(\"1ns\");\n    c->trace->set_time_resolution(\"1ns\");\n    \
                 c->trace->open(path);\n    if (!c->trace->isOpen()) {{\n        c->trace.reset();\n        return -1;\n    }}\n    return 0;"
            )
        } else {
            "    (void)c;\n    (void)path;\n    return -2;".to_string()
        },
        trace_close = if traced {
            "    if (c->trace) {\n        c->trace->close();\n        c->trace.reset();\n    }".to_string()
        } else {
            "    (void)c;".to_string()
        },
        coverage_write = if m.coverage {
            "    c->ctx->coveragep()->write(path);\n    return 0;".to_string()
        } else {
            "    (void)c;\n    (void)path;\n    return -1;".to_string()
        },
    )
    .unwrap();
    Ok(s)
}
