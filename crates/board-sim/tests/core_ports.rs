//! The wrapper's `core_*` outputs (rtl/xem3010_sim.v) are exactly the ports of `scan_core` as scan-iface lists
//! them, names and widths: a core port added to scan-iface without its wrapper output (or the reverse) fails
//! here, so the board's lockstep check cannot silently skip a port.

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};

use board_sim::{pins, Board};
use scan_golden::Golden;
use scan_iface::{ScanCoreModel, INPUT_PORTS, OUTPUT_PORTS};

#[test]
fn core_ports_cover_every_scan_core_port() {
    let wrapper: BTreeSet<(String, u32)> = pins::OUTPUT_PORTS
        .iter()
        .filter(|p| p.name.starts_with("core_"))
        .map(|p| (p.name.to_string(), p.width))
        .collect();
    let iface: BTreeSet<(String, u32)> = INPUT_PORTS
        .iter()
        .map(|(n, w, _)| (format!("core_{n}"), *w))
        .chain(OUTPUT_PORTS.iter().map(|p| (format!("core_{}", p.name), p.width)))
        .collect();
    let missing: Vec<_> = iface.difference(&wrapper).collect();
    let extra: Vec<_> = wrapper.difference(&iface).collect();
    assert!(missing.is_empty() && extra.is_empty(), "not in the wrapper: {missing:?}; not in scan-iface: {extra:?}");
    assert_eq!(wrapper.len(), INPUT_PORTS.len() + OUTPUT_PORTS.len());
}

/// The board's core, fed to the golden model port for port, agrees every edge through power-up reset and an
/// idle board with the ADC pins moving; its sampled ADC input is the ADC pins of the edge before (the top's one
/// input register adc_q), so a stale or misrouted `core_adc_i` fails here.
#[test]
fn the_board_core_follows_the_golden_model_from_power_up() {
    let mut b = Board::new().unwrap();
    let applied = Arc::new(Mutex::new(Vec::new()));
    let a = applied.clone();
    let mut k = 0u16;
    b.set_adc(move |_, _| {
        k = k.wrapping_add(37) & 0x3FFF;
        a.lock().unwrap().push(k);
        k
    });
    let mut g = Golden::new();
    for c in 0..400usize {
        b.step();
        let (i, o) = b.core_ports();
        if c >= 1 {
            assert_eq!(i.adc, applied.lock().unwrap()[c - 1], "edge {c}");
        }
        assert_eq!(g.step(&i), o, "edge {c}: {i:?}");
    }
    assert_eq!(b.core_ports().0.rst, 0, "the reset chain released");
}
