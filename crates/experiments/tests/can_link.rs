//! `square --link can`: the positions travel as CAN frames (crates/can-bus) and the loop still tracks.

use scan_experiments::square::{self, Link, PathSpec, SquareConfig};
use scan_experiments::Preset;

fn small_square(seed: u64, link: Link) -> SquareConfig {
    let mut cfg = SquareConfig::new(Preset::Tungsten, seed);
    cfg.golden_only = true;
    // 4 um at the paper's 320 um/s: 12.5 ms per edge.
    cfg.path = PathSpec::Square { origin_nm: None, side_nm: 4000.0, edge_s: 0.0125 };
    cfg.link = link;
    cfg
}

#[test]
fn can_link_delivers_every_position_in_time_and_keeps_the_deviation() {
    let direct = square::run(&small_square(3, Link::Direct)).unwrap();
    let can = square::run(&small_square(3, Link::can(false))).unwrap();
    let c = can.can.expect("a CAN report");
    assert!(direct.can.is_none());
    // Every update went over the link, once, with a good CRC.
    assert_eq!(c.frames as usize, can.updates);
    assert_eq!((c.lost, c.duplicated, c.crc_errors, c.rejected, c.in_flight), (0, 0, 0, 0, 0));
    // Age: at least the frame itself (107 unstuffed bits from SOF through the 6th EOF bit, 1 us each), at most the
    // issue's 0.2 ms.
    assert!(c.position_age_ms.median >= 0.107 && c.position_age_ms.max <= 0.2, "{:?}", c.position_age_ms);
}

/// The target on the paper's run (`scangen square`, golden core): the CAN link must not make the
/// deviation worse, max deviation with `--link can` at most 10 % above `--link direct`. One seed's maximum is one
/// sample (the two links differ by up to +-25 % from seed to seed, either way), so the test compares the mean of
/// the maxima over seeds 1..=5, and every run's link statistics.
#[test]
fn paper_square_max_deviation_over_can_at_most_10_percent_above_direct() {
    let (mut d_sum, mut k_sum) = (0.0, 0.0);
    for seed in 1..=5 {
        let mut cfg = SquareConfig::new(Preset::Tungsten, seed);
        cfg.golden_only = true;
        let direct = square::run(&cfg).unwrap();
        cfg.link = Link::can(false);
        let can = square::run(&cfg).unwrap();
        let (d, k) = (direct.deviation_true.max_nm, can.deviation_true.max_nm);
        let c = can.can.unwrap();
        println!("seed {seed}: max deviation direct {d:.1} nm, can {k:.1} nm; age {:?}", c.position_age_ms);
        assert!(c.position_age_ms.max <= 0.2 && c.lost == 0 && c.duplicated == 0, "seed {seed}: {c:?}");
        d_sum += d;
        k_sum += k;
    }
    let (d, k) = (d_sum / 5.0, k_sum / 5.0);
    assert!(k <= 1.10 * d, "CAN link mean max deviation {k:.1} nm more than 10 % above direct {d:.1} nm");
}

#[test]
fn can_link_rtl_in_lockstep_gives_the_golden_run() {
    let mut cfg = small_square(4, Link::can(true));
    cfg.path = PathSpec::Square { origin_nm: None, side_nm: 2000.0, edge_s: 0.00625 };
    let rtl = square::run(&cfg).unwrap();
    cfg.link = Link::can(false);
    let golden = square::run(&cfg).unwrap();
    let (r, g) = (rtl.can.unwrap(), golden.can.unwrap());
    assert!(r.lockstep_cycles > 500_000, "{r:?}");
    assert_eq!(g.lockstep_cycles, 0);
    assert_eq!((r.frames, r.position_age_ms), (g.frames, g.position_age_ms));
    assert_eq!(rtl.deviation_true.max_nm.to_bits(), golden.deviation_true.max_nm.to_bits());
}
