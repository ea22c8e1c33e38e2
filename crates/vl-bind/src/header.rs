//! The port list of a Verilated model, read from the model header Verilator generates (`<prefix>.h`, the
//! `// PORTS` block). Every port is one `VL_<DIR><SIZE>(&name,msb,lsb[,words]);` line, in Verilator's order
//! (grouped by storage size, declaration order within a group); anything else in the block is a port type the
//! binding does not support (unpacked arrays, `real`, wider than 64 bits), reported by name.

use crate::Error;

/// Direction of a top-level port.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dir {
    In,
    Out,
    InOut,
}

/// One top-level port as Verilator stores it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Port {
    /// The Verilog name (as the model's C++ member).
    pub name: String,
    pub dir: Dir,
    /// Width in bits (msb - lsb + 1).
    pub width: u32,
    /// The lsb index of the declaration (`[msb:lsb]`); the value is stored right-aligned whatever it is.
    pub lsb: u32,
}

impl Port {
    /// Storage bytes of the Rust/C field: 1, 2, 4 or 8.
    pub fn bytes(&self) -> u32 {
        match self.width {
            0..=8 => 1,
            9..=16 => 2,
            17..=32 => 4,
            _ => 8,
        }
    }

    /// The Rust type of the field.
    pub fn rust_type(&self) -> &'static str {
        match self.bytes() {
            1 => "u8",
            2 => "u16",
            4 => "u32",
            _ => "u64",
        }
    }

    /// The C type of the field.
    pub fn c_type(&self) -> &'static str {
        match self.bytes() {
            1 => "uint8_t",
            2 => "uint16_t",
            4 => "uint32_t",
            _ => "uint64_t",
        }
    }

    /// All-ones mask of the port width.
    pub fn mask(&self) -> u64 {
        if self.width >= 64 {
            u64::MAX
        } else {
            (1u64 << self.width) - 1
        }
    }
}

/// Parse the `// PORTS` block of a Verilator model header. `header` is the file's text, `what` names the file
/// and the top in errors.
pub fn parse_ports(header: &str, top: &str) -> Result<Vec<Port>, Error> {
    let mut lines = header.lines().map(str::trim);
    if !lines.by_ref().any(|l| l == "// PORTS") {
        return Err(Error::Header(format!("no `// PORTS` block in the model header of `{top}`")));
    }
    let mut ports = Vec::new();
    for l in lines {
        if l.starts_with("// CELLS") || l.starts_with("// Root instance") || l.starts_with("// CONSTRUCTORS") {
            break;
        }
        if l.is_empty() || l.starts_with("//") {
            continue;
        }
        ports.push(parse_port_line(l, top)?);
    }
    Ok(ports)
}

/// The identifier a port line declares, for error messages: the last identifier-like token.
fn declared_name(l: &str) -> String {
    // `VL_IN8(&name,...)`, `VL_IN8((&name)[4],...)`, `double &name;`: the identifier after the first `&`.
    let after = l.split_once('&').map(|x| x.1).unwrap_or(l);
    let name: String = after.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
    if name.is_empty() {
        l.to_string()
    } else {
        name
    }
}

fn parse_port_line(l: &str, top: &str) -> Result<Port, Error> {
    let unsupported =
        |why: &str| Error::UnsupportedPort { top: top.to_string(), port: declared_name(l), why: why.to_string() };
    // Verilator 5.04x declares unpacked-array ports as `VlUnpacked<CData/*7:0*/, 4> &arr;` (5.006: `VL_IN8((&arr)[4], ..)`).
    if l.starts_with("VlUnpacked<") {
        return Err(unsupported("unpacked array port (only packed vectors of 1..64 bits are bound)"));
    }
    let Some(rest) = l.strip_prefix("VL_") else {
        // e.g. `double &r;` (a real port) or a string.
        return Err(Error::UnsupportedPort {
            top: top.to_string(),
            port: declared_name(l),
            why: format!("type `{}` is not a packed bit vector (only 1..64-bit packed ports are bound)", l),
        });
    };
    let open = rest.find('(').ok_or_else(|| unsupported("unrecognised declaration"))?;
    let (kind, args) = (&rest[..open], &rest[open + 1..]);
    let args = args.strip_suffix(");").ok_or_else(|| unsupported("unrecognised declaration"))?;
    let (dir, size) = if let Some(s) = kind.strip_prefix("INOUT") {
        (Dir::InOut, s)
    } else if let Some(s) = kind.strip_prefix("IN") {
        (Dir::In, s)
    } else if let Some(s) = kind.strip_prefix("OUT") {
        (Dir::Out, s)
    } else {
        return Err(unsupported(&format!("unknown port macro VL_{kind}")));
    };
    if args.starts_with("(&") {
        return Err(unsupported("unpacked array port (only packed vectors of 1..64 bits are bound)"));
    }
    let parts: Vec<&str> = args.split(',').map(str::trim).collect();
    let name = parts.first().and_then(|p| p.strip_prefix('&')).ok_or_else(|| unsupported("no port name"))?;
    if size == "W" {
        return Err(unsupported(&format!(
            "{} bits wide; ports wider than 64 bits are not supported (split it, or keep it internal)",
            parts.get(1).and_then(|m| m.parse::<u32>().ok()).map(|m| m + 1).unwrap_or(0)
        )));
    }
    if !matches!(size, "" | "8" | "16" | "64") || parts.len() != 3 {
        return Err(unsupported(&format!("unrecognised declaration `{l}`")));
    }
    let msb: u32 = parts[1].parse().map_err(|_| unsupported("unparsable msb"))?;
    let lsb: u32 = parts[2].parse().map_err(|_| unsupported("unparsable lsb"))?;
    if msb < lsb {
        return Err(unsupported("msb below lsb"));
    }
    let width = msb - lsb + 1;
    if width > 64 {
        return Err(unsupported(&format!("{width} bits wide; ports wider than 64 bits are not supported")));
    }
    Ok(Port { name: name.to_string(), dir, width, lsb })
}

#[cfg(test)]
mod tests {
    use super::*;

    const HDR: &str = "class Vt {\n  public:\n\n    // PORTS\n    // The application code writes and reads these signals to\n    // propagate new values into/out from the Verilated model.\n    VL_IN8(&clk,0,0);\n    VL_IN8(&rst_n,0,0);\n    VL_INOUT8(&bus,7,0);\n    VL_OUT16(&dac,13,0);\n    VL_IN(&x,27,0);\n    VL_OUT64(&sw,47,0);\n    VL_IN8(&hi,7,4);\n\n    // CELLS\n    VL_IN8(&not_a_port,0,0);\n";

    #[test]
    fn ports_with_directions_widths_and_storage() {
        let p = parse_ports(HDR, "t").unwrap();
        let got: Vec<(&str, Dir, u32, &str)> =
            p.iter().map(|p| (p.name.as_str(), p.dir, p.width, p.rust_type())).collect();
        assert_eq!(
            got,
            vec![
                ("clk", Dir::In, 1, "u8"),
                ("rst_n", Dir::In, 1, "u8"),
                ("bus", Dir::InOut, 8, "u8"),
                ("dac", Dir::Out, 14, "u16"),
                ("x", Dir::In, 28, "u32"),
                ("sw", Dir::Out, 48, "u64"),
                ("hi", Dir::In, 4, "u8"),
            ]
        );
        assert_eq!(p[6].lsb, 4);
        assert_eq!(p[5].mask(), (1 << 48) - 1);
    }

    fn err(line: &str) -> String {
        let h = format!("// PORTS\n    VL_IN8(&clk,0,0);\n    {line}\n// CELLS\n");
        parse_ports(&h, "top_x").unwrap_err().to_string()
    }

    #[test]
    fn unsupported_ports_are_named() {
        let e = err("VL_IN8((&arr)[4],7,0);");
        assert!(e.contains("`arr`") && e.contains("unpacked array") && e.contains("top_x"), "{e}");
        let h = "// PORTS\n    VL_IN8(&clk,0,0);\n    VlUnpacked<CData/*7:0*/, 4> &arr;\n\n";
        let e = parse_ports(h, "top_y").unwrap_err().to_string();
        assert!(e.contains("`arr`") && e.contains("unpacked array"), "{e}");
        let e = err("VL_INW(&wide,69,0,3);");
        assert!(e.contains("`wide`") && e.contains("70 bits"), "{e}");
        let e = err("double &r;");
        assert!(e.contains("`r`") && e.contains("not a packed bit vector"), "{e}");
        let e = err("VL_OUT8((&o2)[2],3,0);");
        assert!(e.contains("`o2`"), "{e}");
    }

    #[test]
    fn a_header_without_ports_block_is_an_error() {
        assert!(parse_ports("class V {};", "t").is_err());
    }
}
