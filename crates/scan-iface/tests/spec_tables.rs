//! The port table (SPEC section 3) and the register maps (sections 8 and 12) of `rtl/SPEC.md`, read from the
//! document, against this crate's port tables and register constants: a width or an address changed on one
//! side only fails here.

use scan_iface::*;

const SPEC: &str = include_str!("../../../rtl/SPEC.md");

fn section(n: u32) -> &'static str {
    let start = SPEC.find(&format!("\n## {n}. ")).unwrap_or_else(|| panic!("no section {n}"));
    let rest = &SPEC[start + 1..];
    let end = rest[3..].find("\n## ").map_or(rest.len(), |e| e + 3);
    &rest[..end]
}

/// Table rows of a section as trimmed cells.
fn rows(sec: &str) -> Vec<Vec<&str>> {
    sec.lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("|---"))
        .map(|l| l.trim_matches('|').split(" | ").map(str::trim).collect())
        .collect()
}

#[test]
fn port_table_matches_the_spec() {
    let mut spec_ports: Vec<(String, String, u32)> = Vec::new();
    for r in rows(section(3)) {
        if r[0] == "port" {
            continue;
        }
        let width: u32 = r[2].trim_end_matches(" each").parse().unwrap_or_else(|_| panic!("width `{}`", r[2]));
        for name in r[0].split(", ") {
            spec_ports.push((name.trim_matches('`').to_string(), r[1].to_string(), width));
        }
    }
    let mut outs: Vec<(String, u32)> = spec_ports.iter().filter(|p| p.1 == "out").map(|p| (p.0.clone(), p.2)).collect();
    let mut ins: Vec<(String, u32)> =
        spec_ports.iter().filter(|p| p.1 == "in" && p.0 != "clk_i").map(|p| (p.0.clone(), p.2)).collect();
    let mut ours_out: Vec<(String, u32)> = OUTPUT_PORTS.iter().map(|p| (p.name.to_string(), p.width)).collect();
    let mut ours_in: Vec<(String, u32)> = INPUT_PORTS.iter().map(|p| (p.0.to_string(), p.1)).collect();
    for v in [&mut outs, &mut ins, &mut ours_out, &mut ours_in] {
        v.sort();
    }
    assert_eq!(ours_out, outs, "OUTPUT_PORTS against SPEC section 3");
    assert_eq!(ours_in, ins, "INPUT_PORTS against SPEC section 3");
}

#[test]
fn register_maps_match_the_spec() {
    let mut spec: Vec<(u8, String)> = Vec::new();
    for n in [8, 12, 14] {
        for r in rows(section(n)) {
            if let (Some(a), Some(name)) = (r[0].strip_prefix("0x"), r[1].strip_prefix('`')) {
                if !a.contains("..") {
                    spec.push((u8::from_str_radix(a, 16).unwrap(), name.trim_end_matches('`').to_string()));
                }
            }
        }
    }
    spec.sort();
    let ours: Vec<(u8, String)> = [
        (REG_DELAY, "DELAY"),
        (REG_ERR_CLEAR, "ERR_CLEAR"),
        (REG_XF_M00, "XF_M00"),
        (REG_XF_M01, "XF_M01"),
        (REG_XF_M10, "XF_M10"),
        (REG_XF_M11, "XF_M11"),
        (REG_XF_CX, "XF_CX"),
        (REG_XF_CY, "XF_CY"),
        (REG_XF_OX, "XF_OX"),
        (REG_XF_OY, "XF_OY"),
        (REG_XF_COMMIT, "XF_COMMIT"),
        (REG_REF_CFG, "REF_CFG"),
        (REG_REF_TADDR, "REF_TADDR"),
        (REG_REF_TDATA, "REF_TDATA"),
    ]
    .iter()
    .map(|(a, n)| (*a, n.to_string()))
    .collect();
    assert_eq!(ours, spec);
    // Section 8 says which range the transform owns and which is reserved.
    let s8 = section(8);
    assert!(
        s8.contains("| 0x2..0xA | `XF_*` |")
            && s8.contains("| 0xB..0xC | reserved |")
            && s8.contains("| 0xD..0xF | `REF_*` |"),
        "section 8 map"
    );
}

#[test]
fn flag_bits_match_the_spec() {
    // Section 7: err_o bit order; section 6: record flags (whitespace normalised: the text wraps).
    let norm = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let s7 = norm(section(7));
    for (bit, name) in [(ERR_SAT, "SAT"), (ERR_PIXDROP, "PIXDROP"), (ERR_BADTASK, "BADTASK"), (ERR_CFGERR, "CFGERR")] {
        assert!(s7.contains(&format!("bit {} `{name}`", bit.trailing_zeros())), "err_o bit of {name}");
    }
    assert!(s7.contains(&format!("bit {} `XFSAT`", ERR_XFSAT.trailing_zeros())));
    let s6 = norm(section(6));
    for (bit, name) in [(RFLAG_SAT, "SAT"), (RFLAG_PIXDROP, "PIXDROP"), (RFLAG_RAIL, "RAIL"), (RFLAG_XFSAT, "XFSAT")] {
        assert!(s6.contains(&format!("bit {} `{name}`", bit.trailing_zeros())), "record flag bit of {name}");
    }
}
