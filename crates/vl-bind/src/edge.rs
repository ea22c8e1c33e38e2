//! How the shim makes one rising clock edge: one `eval()` or two.
//!
//! The portable edge is two evaluations: the clock low (inputs settle), then high. For a design whose only
//! trigger is the rising edge of the clock, and which reads the clock nowhere else, the first of them computes
//! nothing the second does not compute again: the input-combinational region runs on every `eval()` with the
//! same inputs and state, and no process is triggered by the clock going low. Verilator detects the edge by
//! comparing the clock with its value at the previous `eval()`, kept in a member of the model's root struct
//! (`__Vtrigrprev__TOP__<clk>` in 5.006, `__Vtrigprevexpr___TOP__<clk>__0` in later 5.x). Setting that member low
//! and the clock high before ONE `eval()` makes the same edge: same outputs, same state, every cycle. The only
//! difference is that the clock is never seen low, which nothing in such a design can observe.
//!
//! [`analyse`] decides from Verilator's own output: the root header's trigger members and the trigger
//! descriptions and clock reads in the generated C++. Anything it does not recognise (another trigger, a
//! falling edge, the clock read as data, a Verilator whose output it does not know) keeps the two-eval edge,
//! with the reason.

use std::fs;
use std::path::Path;

/// The edge a model's shim uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum EdgeEval {
    /// One `eval()` per edge: `prev` (the clock's previous-value member of the root struct) is set low and
    /// the clock high before it.
    One { prev: String },
    /// Two `eval()` calls per edge (the clock low, then high), and why one is not enough.
    Two { why: String },
}

impl EdgeEval {
    /// Evaluations per edge (1 or 2).
    pub fn evals(&self) -> u32 {
        match self {
            EdgeEval::One { .. } => 1,
            EdgeEval::Two { .. } => 2,
        }
    }
    /// One line for the generated module's docs and constants.
    pub fn describe(&self) -> String {
        match self {
            EdgeEval::One { prev } => format!("one eval per edge ({prev} set low, the clock high)"),
            EdgeEval::Two { why } => format!("two evals per edge: {why}"),
        }
    }
}

fn two(why: impl Into<String>) -> EdgeEval {
    EdgeEval::Two { why: why.into() }
}

/// The trigger descriptions in Verilator's generated debug code: "... trigger index N is active: DESC\n".
fn trigger_descriptions(cpp: &str) -> Vec<String> {
    const KEY: &str = "trigger index ";
    let mut out = Vec::new();
    let mut rest = cpp;
    while let Some(k) = rest.find(KEY) {
        rest = &rest[k + KEY.len()..];
        let Some(c) = rest.find(" is active: ") else { break };
        let after = &rest[c + " is active: ".len()..];
        let end = after.find("\\n").or_else(|| after.find('"')).unwrap_or(after.len());
        out.push(after[..end].trim().to_string());
    }
    out
}

fn is_word(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// Whether `s` contains `w` as a whole identifier.
fn has_word(s: &str, w: &str) -> bool {
    let b = s.as_bytes();
    let mut from = 0;
    while let Some(k) = s[from..].find(w) {
        let i = from + k;
        let j = i + w.len();
        if (i == 0 || !is_word(b[i - 1])) && (j == b.len() || !is_word(b[j])) {
            return true;
        }
        from = i + 1;
    }
    false
}

/// `st` with its string literals emptied (debug messages and error texts name the clock).
fn without_strings(st: &str) -> String {
    let mut out = String::with_capacity(st.len());
    let mut in_str = false;
    let mut esc = false;
    for c in st.chars() {
        if in_str {
            if esc {
                esc = false;
            } else if c == '\\' {
                esc = true;
            } else if c == '"' {
                in_str = false;
                out.push(c);
            }
            continue;
        }
        if c == '"' {
            in_str = true;
        }
        out.push(c);
    }
    out
}

/// A statement (whitespace and string contents removed) that mentions the clock, and is one of the forms the
/// edge logic itself generates, with no other read of the clock: the rising-edge trigger, the previous-value
/// update, the input's width check, the port's reset at construction, the model class's port reference.
fn clock_use_is_edge_logic(st: &str, clk: &str, prev: &str) -> bool {
    let only = |pat: &str| st.contains(pat) && !has_word(&st.replacen(pat, "", 1), clk);
    for s in ["vlSelf->", "vlSelfRef."] {
        let c = format!("{s}{clk}");
        let p = format!("{s}{prev}");
        // __VactTriggered... = [(QData)((IData)(]((IData)(S clk)&(~(IData)(S prev)))[))]
        if st.contains("__VactTriggered") && only(&format!("(IData)({c})&(~(IData)({p}))")) {
            return true;
        }
        if only(&format!("{p}={c}")) && st.ends_with(&format!("={c}")) {
            return true;
        }
        if st.contains("overWidthError(") && only(&format!("({c}&0x")) {
            return true;
        }
        if st.ends_with(&format!("{c}=0")) && only(&format!("{c}=0")) {
            return true;
        }
        // VL_RAND_RESET_I(1) (5.006), VL_SCOPED_RAND_RESET_I(1, hash, seed) (5.04x): the port's reset value.
        if st.ends_with(')') && (only(&format!("{c}=VL_RAND_RESET")) || only(&format!("{c}=VL_SCOPED_RAND_RESET"))) {
            return true;
        }
    }
    only(&format!("{clk}{{vlSymsp->TOP.{clk}}}"))
}

/// Decide the edge of the model verilated into `mdir` with file prefix `prefix` and clock port `clk`.
pub fn analyse(mdir: &Path, prefix: &str, clk: &str) -> EdgeEval {
    let root_h = mdir.join(format!("{prefix}___024root.h"));
    let Ok(h) = fs::read_to_string(&root_h) else {
        return two(format!("no root header {} (unknown Verilator output layout)", root_h.display()));
    };
    let prevs: Vec<&str> = h
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .filter(|w| w.starts_with("__Vtrigrprev") || w.starts_with("__Vtrigprevexpr"))
        .collect();
    let mut uniq = prevs.clone();
    uniq.sort_unstable();
    uniq.dedup();
    let known = [format!("__Vtrigrprev__TOP__{clk}"), format!("__Vtrigprevexpr___TOP__{clk}__0")];
    let prev = match uniq.as_slice() {
        [p] if known.iter().any(|k| k == p) => p.to_string(),
        [] => return two("no trigger member for the clock in the root header (unknown Verilator output layout)"),
        _ => return two(format!("the design is triggered by more than the clock: {}", uniq.join(", "))),
    };

    let mut cpp = String::new();
    let Ok(rd) = fs::read_dir(mdir) else {
        return two(format!("cannot list {}", mdir.display()));
    };
    let mut files: Vec<_> =
        rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|e| e == "cpp")).collect();
    files.sort();
    for f in &files {
        match fs::read_to_string(f) {
            Ok(t) => cpp.push_str(&t),
            Err(e) => return two(format!("cannot read {}: {e}", f.display())),
        }
        cpp.push('\n');
    }
    let descs: Vec<String> = trigger_descriptions(&cpp).into_iter().filter(|d| !d.starts_with("Internal '")).collect();
    let rise = format!("@(posedge {clk})");
    if descs.is_empty() {
        return two("no trigger description in the generated code (unknown Verilator output layout)");
    }
    if let Some(d) = descs.iter().find(|d| **d != rise) {
        return two(format!("a process is triggered by `{d}`, not only by `{rise}`"));
    }
    // Strip line comments (generated code comments out signal widths, etc.), then look at every statement.
    let code: String = cpp
        .lines()
        .map(|l| match l.find("//") {
            Some(k) if !l[..k].contains('"') => &l[..k],
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n");
    for st in code.split(';') {
        let flat: String = without_strings(st).chars().filter(|c| !c.is_whitespace()).collect();
        if !has_word(&flat, clk) {
            continue;
        }
        if !clock_use_is_edge_logic(&flat, clk, &prev) {
            let shown: String = st.split_whitespace().collect::<Vec<_>>().join(" ");
            let shown: String = shown.chars().take(160).collect();
            return two(format!("the design reads the clock `{clk}` as data: `{shown}`"));
        }
    }
    EdgeEval::One { prev }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptions_and_words() {
        let c = "VL_DBG_MSGF(\"  'act' region trigger index 0 is active: @(posedge clk)\\n\");\n\
                 VL_DBG_MSGS(\" '\" + tag + \"' region trigger index 1 is active: @(negedge clk)\\n\");";
        assert_eq!(trigger_descriptions(c), ["@(posedge clk)", "@(negedge clk)"]);
        assert!(has_word("a->clk)", "clk"));
        assert!(!has_word("a->clk_i", "clk"));
        assert!(!has_word("xclk", "clk"));
        assert_eq!(without_strings(r#"f("a \" clk") + clk"#), r#"f("") + clk"#);
    }

    #[test]
    fn edge_statements_of_both_verilator_generations() {
        let p5 = "__Vtrigrprev__TOP__clk";
        assert!(clock_use_is_edge_logic(
            "vlSelf->__VactTriggered.at(0U)=((IData)(vlSelf->clk)&(~(IData)(vlSelf->__Vtrigrprev__TOP__clk)))",
            "clk",
            p5
        ));
        assert!(clock_use_is_edge_logic("vlSelf->__Vtrigrprev__TOP__clk=vlSelf->clk", "clk", p5));
        let p48 = "__Vtrigprevexpr___TOP__clk__0";
        assert!(clock_use_is_edge_logic(
            "vlSelfRef.__VactTriggered[0U]=(QData)((IData)(((IData)(vlSelfRef.clk)&(~(IData)(vlSelfRef.__Vtrigprevexpr___TOP__clk__0)))))",
            "clk",
            p48
        ));
        // The clock as data, or a falling-edge trigger, is not edge logic.
        assert!(!clock_use_is_edge_logic("vlSelf->q=((IData)(vlSelf->clk)&(IData)(vlSelf->a))", "clk", p5));
        assert!(!clock_use_is_edge_logic(
            "vlSelf->__VactTriggered.at(1U)=((~(IData)(vlSelf->clk))&(IData)(vlSelf->__Vtrigrprev__TOP__clk))",
            "clk",
            p5
        ));
    }
}
