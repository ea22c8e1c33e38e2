//! The word protocol against rtl/board/README.md's tables, word by word, and the decoder's errors. The
//! FPGA -> host words here are written from the README's tables (`result_words`), not by the crate's code.

use board_proto::{
    encode_can_frame, encode_can_status_req, encode_reg_write, encode_status_req, encode_task, CanStatus, Decoder,
    Packet, REFINE_P_MAX,
};
use proptest::prelude::*;
use scan_iface::{enc28, HwTask, Pixel, RefineSums, ResultRecord};

fn bytes(words: &[u16]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

/// README RESULT: header, p0 .. p18 from the record, p19 = XOR of header[11:0] and p0 .. p18.
fn result_words(r: &ResultRecord) -> Vec<u16> {
    let f = r.refine;
    let (rf, rg) = ((f.f as u64) & ((1 << 40) - 1), (f.g as u64) & ((1 << 40) - 1));
    let mut w = vec![
        0xA100 | r.id as u16,
        r.flags as u16,
        (r.sw >> 32) as u16,
        (r.sw >> 16) as u16,
        r.sw as u16,
        (r.sv >> 16) as u16,
        r.sv as u16,
        r.pmin,
        r.pmax,
        r.count,
        r.nabove,
        ((f.ok as u16) << 15) | (f.k as u16 & 0x1f),
        (f.p >> 16) as u16,
        f.p as u16,
        (rf >> 32) as u16,
        (rf >> 16) as u16,
        rf as u16,
        (rg >> 32) as u16,
        (rg >> 16) as u16,
        rg as u16,
    ];
    w.push(w.iter().fold(0, |a, x| a ^ x) ^ 0xA000);
    w
}

/// Recompute the check word of RESULT words (after editing a payload word on purpose).
fn recheck(w: &mut [u16]) {
    w[20] = w[..20].iter().fold(0, |a, x| a ^ x) ^ 0xA000;
}

#[test]
fn task_words_follow_the_readme_table() {
    let t = HwTask {
        x: 0x00AB_CDEF,
        y: 0x0012_3456,
        dx: enc28(-1),
        dy: enc28(-(1 << 27)),
        n: 16384,
        avg: 14,
        settle: 0xBEEF,
        thresh: 16383,
        id: 0x5A,
        mode: 3,
        cont: true,
    };
    let w = encode_task(&t).unwrap();
    assert_eq!(
        w,
        [
            0xA10C, // sync A, TASK, length 12
            0x00AB, 0xCDEF, // x[27:16], x[15:0]
            0x0012, 0x3456, // y
            0x0FFF, 0xFFFF, // dx = -1 in 28 bits
            0x0800, 0x0000, // dy = -2^27
            0x4000, // n = 16384 in [14:0]
            0xBEEF, // settle
            0x3FFF, // thresh
            0x5AE7, // id 0x5A, avg 14, -, cont 1, mode 3
        ]
    );
    assert_eq!(encode_reg_write(10, 0x1234_5678).unwrap(), [0xA203, 0x000A, 0x1234, 0x5678]);
    assert_eq!(encode_status_req(), [0xA300]);
    assert_eq!(encode_reg_write(16, 0).unwrap_err().field, "reg addr");
    // CAN_FRAME: p0 {-, dlc[3:0], id[10:0]}, then data[63:48] .. data[15:0]; CAN_STATUS_REQ.
    assert_eq!(
        encode_can_frame(0x7A5, 8, 0x0011_2233_4455_6677).unwrap(),
        [0xA405, 0x47A5, 0x0011, 0x2233, 0x4455, 0x6677]
    );
    assert_eq!(encode_can_status_req(), [0xA500]);
    let e = encode_can_frame(0x800, 0, 0).unwrap_err();
    assert!(e.field == "can id" && e.to_string().contains("0 ..= 0x7FF"), "{e}");
    assert_eq!(encode_can_frame(1, 16, 0).unwrap_err().field, "can dlc");
}

#[test]
fn result_pixel_status_decode_as_the_readme_says() {
    // RESULT id 0x42 with refinement fields: rok, k* = -3, P = 0x0ABC_DEF1, F = -2^36 (0xF0_0000_0000),
    // G = 2^36 - 1 (0x0F_FFFF_FFFF). The check word is the XOR of header[11:0] and p0 .. p18 (python3, by hand):
    // 0x07A5.
    let res = [
        0xA142, 0x000B, 0x1234, 0x5678, 0x9ABC, 0xDEF0, 0x1357, 0x0111, 0x3FFF, 0x7FFF, 0x0005, // CoG fields
        0x801D, 0x0ABC, 0xDEF1, 0x00F0, 0x0000, 0x0000, 0x000F, 0xFFFF, 0xFFFF, // refinement fields
        0x07A5, // check word
    ];
    assert_eq!(res[..20].iter().fold(0, |a, x| a ^ x) ^ 0xA000, res[20], "the hand-computed check word");
    let words: Vec<u16> = res
        .iter()
        .copied()
        .chain([
            0xA207, 0x8003, 0x2ABC, // PIXEL id 7, last, index 3, value 0x2ABC
            0xA309, 0x9F3F, 1, 2, 3, 4, 5, 6, 0x0202, // STATUS seq 9, busy, err 0x1F, delay 63, version 2
        ])
        .collect();
    let mut d = Decoder::new();
    d.push(&bytes(&words));
    let r = match d.next_packet() {
        Some(Ok(Packet::Result(r))) => r,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        r,
        ResultRecord {
            id: 0x42,
            flags: 0xB,
            sw: 0x1234_5678_9ABC,
            sv: 0xDEF0_1357,
            pmin: 0x111,
            pmax: 0x3FFF,
            count: 0x7FFF,
            nabove: 5,
            refine: RefineSums { ok: true, k: -3, p: 0x0ABC_DEF1, f: -(1 << 36), g: (1 << 36) - 1 },
        }
    );
    match d.next_packet() {
        Some(Ok(Packet::Pixel(p))) => assert_eq!(p, Pixel { id: 7, last: true, index: 3, value: 0x2ABC }),
        other => panic!("{other:?}"),
    }
    match d.next_packet() {
        Some(Ok(Packet::Status(s))) => {
            assert_eq!((s.seq, s.busy, s.err, s.delay), (9, true, 0x1F, 63));
            assert_eq!(
                (s.cnt_sat, s.cnt_pixdrop, s.cnt_badtask, s.cnt_cfgerr, s.cnt_xfsat, s.bad_headers),
                (1, 2, 3, 4, 5, 6)
            );
            assert_eq!((s.pin_latency, s.proto_version), (2, 2));
        }
        other => panic!("{other:?}"),
    }
    assert!(d.next_packet().is_none());
    assert_eq!(d.bytes_seen(), 2 * words.len() as u64);
}

#[test]
fn can_status_fields_as_the_readme_table() {
    // p0 {state 2, -, tec 0x1A5, q_level 7}, p1 {rec 0x81, -, flags 5, mode 8}, then the counters.
    let w = [0xA409, 0x9A57, 0x8158, 0x1234, 0x5678, 0x0102, 0x0304, 0x0506, 0x0708, 0x0900];
    let mut d = Decoder::default();
    d.push_words(&w[..9]);
    assert_eq!(d.next_packet(), None, "CAN_STATUS incomplete");
    d.push_words(&w[9..]);
    let want = CanStatus {
        seq: 9,
        state: 2,
        tec: 0x1A5,
        rec: 0x81,
        q_level: 7,
        flags: 5,
        mode: 8,
        txok: 0x1234,
        rxok: 0x5678,
        ovf: 1,
        rej: 2,
        arb: 3,
        bit: 4,
        ack: 5,
        stuff: 6,
        form: 7,
        crc: 8,
        busoff: 9,
    };
    assert_eq!(d.next_packet(), Some(Ok(Packet::CanStatus(want))));
}

/// A refined record whose fields are all legal.
fn refined() -> ResultRecord {
    ResultRecord {
        id: 1,
        count: 64,
        refine: RefineSums { ok: true, k: 2, p: 123_456, f: 0x12_3456_789A, g: -0x0F_0000_0001 },
        ..Default::default()
    }
}

#[test]
fn malformed_packets_name_offset_field_and_range_and_decoding_resumes() {
    let res = result_words(&ResultRecord { id: 1, ..Default::default() });
    let edit = |w: &[u16], k: usize, v: u16| {
        let mut w = w.to_vec();
        w[k] = v;
        recheck(&mut w);
        w
    };
    let rf = result_words(&refined());
    let mut bad_check = rf.clone();
    bad_check[16] ^= 0x0100; // a refinement word (F[15:0]) corrupted on the link: only the check word shows it
                             // (words, byte offset of the error, field)
    let cases: Vec<(Vec<u16>, u64, &str)> = vec![
        (vec![0x5207, 0x0000, 0x0000], 0, "header sync nibble [15:12]"),
        (vec![0xA507, 0x0000, 0x0000], 0, "header type [11:8]"),
        (vec![0xA207, 0x4000, 0x0000], 2, "PIXEL p0 reserved bit [14]"),
        (vec![0xA207, 0x0000, 0x4000], 4, "PIXEL p1 value [15:14]"),
        (edit(&res, 1, 0x0010), 2, "RESULT p0 reserved bits [15:4]"),
        (edit(&res, 9, 0x8000), 18, "RESULT p8 count [15]"),
        (bad_check, 40, "RESULT p19 check word"),
        (edit(&rf, 11, 0x8020 | 2), 22, "RESULT p10 reserved bits [14:5]"),
        (edit(&rf, 11, 0x8010), 22, "RESULT p10 rk [4:0]"),
        (edit(&rf, 12, 0x1000), 24, "RESULT p11 rp [15:12]"),
        (
            edit(&edit(&rf, 12, ((REFINE_P_MAX + 1) >> 16) as u16), 13, (REFINE_P_MAX + 1) as u16),
            24,
            "RESULT p11:p12 rp",
        ),
        (edit(&rf, 14, 0x0100), 28, "RESULT p13 rf [15:8]"),
        (edit(&rf, 14, 0x0020), 28, "RESULT p13 rf [7:5]"),
        (edit(&rf, 17, 0x00C0), 34, "RESULT p16 rg [7:5]"),
        (edit(&res, 16, 0x0001), 32, "RESULT refinement field of an unrefined record (rok = 0)"),
        (vec![0xA300, 0x0040, 0, 0, 0, 0, 0, 0, 0x0202], 2, "STATUS p0 reserved bits [7:6]"),
        (vec![0xA300, 0, 0, 0, 0, 0, 0, 0, 0x0201], 16, "STATUS p7 protocol version [7:0]"),
        (vec![0xA400, 0, 0, 0, 0, 0, 0, 0, 0, 0x0001], 18, "CAN_STATUS p8 reserved bits [7:0]"),
    ];
    for (words, off, field) in cases {
        let mut d = Decoder::new();
        d.push(&[0x01, 0xA2, 0x00, 0x00, 0x05, 0x00]); // a good pixel first: offsets count from the stream start
        assert!(matches!(d.next_packet(), Some(Ok(Packet::Pixel(_)))));
        let mut w = words.to_vec();
        w.extend([0xA2FF, 0x8001, 0x0009]); // and a good pixel after
        d.push(&bytes(&w));
        match d.next_packet() {
            Some(Err(e)) => {
                assert_eq!((e.offset, e.field), (6 + off, field), "{e}");
                assert!(e.to_string().contains(&format!("byte offset {}", 6 + off)));
                assert!(e.to_string().contains("allowed"), "{e}");
            }
            other => panic!("{field}: {other:?}"),
        }
        // Decoding resumes; the words after the bad one are skipped as headers until the good pixel.
        let mut next = None;
        while let Some(p) = d.next_packet() {
            if let Ok(Packet::Pixel(p)) = p {
                next = Some(p);
            }
        }
        assert_eq!(next, Some(Pixel { id: 0xFF, last: true, index: 1, value: 9 }), "{field}");
    }
}

#[test]
fn every_single_corrupted_result_word_is_caught() {
    // Any change of one word of a RESULT packet (a bit flip, a byte swap, a word of zeros) is an error, never a
    // wrong record: the check word covers the header and every payload word.
    let good = result_words(&refined());
    for k in 0..21 {
        for flip in [0x0001u16, 0x0100, 0x8000, 0xFFFF] {
            let mut w = good.clone();
            w[k] ^= flip;
            let mut d = Decoder::new();
            d.push_words(&w);
            let got = d.drain();
            assert!(
                got.iter().all(|p| !matches!(p, Ok(Packet::Result(_)))) && got.iter().any(|p| p.is_err()),
                "word {k} ^ {flip:#06x}: {got:?}"
            );
        }
    }
}

/// An FPGA-side encoder written from the README's FPGA -> host table, for the round trip property.
fn fpga_words(p: &Packet) -> Vec<u16> {
    match p {
        Packet::Result(r) => result_words(r),
        Packet::Pixel(x) => vec![0xA200 | x.id as u16, ((x.last as u16) << 15) | x.index, x.value],
        _ => unreachable!(),
    }
}

fn refine_sums() -> impl Strategy<Value = RefineSums> {
    prop_oneof![
        Just(RefineSums::default()),
        (-15i8..=15, 0..=REFINE_P_MAX, -(1i64 << 37) + 1..1 << 37, -(1i64 << 37) + 1..1 << 37)
            .prop_map(|(k, p, f, g)| RefineSums { ok: true, k, p, f, g }),
    ]
}

fn packet() -> impl Strategy<Value = Packet> {
    prop_oneof![
        (
            any::<u8>(),
            0u8..16,
            0u64..1 << 48,
            any::<u32>(),
            (0u16..16384, 0u16..16384, 0u16..32768, 0u16..32768),
            refine_sums()
        )
            .prop_map(|(id, flags, sw, sv, (pmin, pmax, count, nabove), refine)| {
                Packet::Result(ResultRecord { id, flags, sw, sv, pmin, pmax, count, nabove, refine })
            }),
        (any::<u8>(), any::<bool>(), 0u16..16384, 0u16..16384)
            .prop_map(|(id, last, index, value)| Packet::Pixel(Pixel { id, last, index, value })),
    ]
}

proptest! {
    /// Any sequence of legal packets, in any chunking, decodes to itself.
    #[test]
    fn any_packet_stream_in_any_chunking_round_trips(ps in prop::collection::vec(packet(), 1..40), cut in 1usize..45) {
        let b = bytes(&ps.iter().flat_map(fpga_words).collect::<Vec<_>>());
        let mut d = Decoder::new();
        let mut got = Vec::new();
        for c in b.chunks(cut) {
            d.push(c);
            while let Some(p) = d.next_packet() {
                got.push(p.unwrap());
            }
        }
        prop_assert_eq!(got, ps);
        prop_assert_eq!(d.pending_bytes(), 0);
    }

    /// Task fields survive the wire: the README's field positions read back give the task.
    #[test]
    fn task_fields_read_back(x in 0u32..1 << 28, y in 0u32..1 << 28, dx in 0u32..1 << 28, dy in 0u32..1 << 28,
                             n in 1u16..=16384, avg in 0u8..=14, settle: u16, thresh in 0u16..16384, id: u8,
                             mode in 1u8..=3, cont: bool) {
        let t = HwTask { x, y, dx, dy, n, avg, settle, thresh, id, mode, cont };
        let w = encode_task(&t).unwrap();
        let f = |h: u16, l: u16| ((h as u32 & 0xfff) << 16) | l as u32;
        let back = HwTask {
            x: f(w[1], w[2]), y: f(w[3], w[4]), dx: f(w[5], w[6]), dy: f(w[7], w[8]),
            n: w[9] & 0x7fff, settle: w[10], thresh: w[11] & 0x3fff,
            id: (w[12] >> 8) as u8, avg: ((w[12] >> 4) & 0xf) as u8, cont: w[12] & 4 != 0, mode: (w[12] & 3) as u8,
        };
        prop_assert_eq!(back, t);
        prop_assert_eq!(w[1] >> 12, 0);
        prop_assert_eq!(w[12] & 8, 0);
    }
}
