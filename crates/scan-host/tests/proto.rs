//! The word protocol against rtl/board/README.md's tables, word by word, and the decoder's errors.

use proptest::prelude::*;
use scan_host::proto::{encode_reg_write, encode_status_req, encode_task, Decoder, Packet};
use scan_iface::{enc28, HwTask, Pixel, ResultRecord};

fn bytes(words: &[u16]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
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
}

#[test]
fn result_pixel_status_decode_as_the_readme_says() {
    let words = [
        0xA142, 0x000B, 0x1234, 0x5678, 0x9ABC, 0xDEF0, 0x1357, 0x0111, 0x3FFF, 0x7FFF, 0x0005, // RESULT id 0x42
        0xA207, 0x8003, 0x2ABC, // PIXEL id 7, last, index 3, value 0x2ABC
        0xA309, 0x9F3F, 1, 2, 3, 4, 5, 6, 0x0201, // STATUS seq 9, busy, err 0x1F, delay 63
    ];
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
            refine: Default::default()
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
            assert_eq!((s.pin_latency, s.proto_version), (2, 1));
        }
        other => panic!("{other:?}"),
    }
    assert!(d.next_packet().is_none());
    assert_eq!(d.bytes_seen(), 2 * words.len() as u64);
}

#[test]
fn malformed_packets_name_offset_field_and_range_and_decoding_resumes() {
    // (words, byte offset of the error, field)
    let cases: &[(&[u16], u64, &str)] = &[
        (&[0x5207, 0x0000, 0x0000], 0, "header sync nibble [15:12]"),
        (&[0xA407, 0x0000, 0x0000], 0, "header type [11:8]"),
        (&[0xA207, 0x4000, 0x0000], 2, "PIXEL p0 reserved bit [14]"),
        (&[0xA207, 0x0000, 0x4000], 4, "PIXEL p1 value [15:14]"),
        (&[0xA101, 0x0010, 0, 0, 0, 0, 0, 0, 0, 0, 0], 2, "RESULT p0 reserved bits [15:4]"),
        (&[0xA101, 0, 0, 0, 0, 0, 0, 0, 0, 0x8000, 0], 18, "RESULT p8 count [15]"),
        (&[0xA300, 0x0040, 0, 0, 0, 0, 0, 0, 0x0201], 2, "STATUS p0 reserved bits [7:6]"),
        (&[0xA300, 0, 0, 0, 0, 0, 0, 0, 0x0202], 16, "STATUS p7 protocol version [7:0]"),
    ];
    for &(words, off, field) in cases {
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

/// An FPGA-side encoder written from the README's FPGA -> host table, for the round trip property.
fn fpga_words(p: &Packet) -> Vec<u16> {
    match p {
        Packet::Result(r) => vec![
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
        ],
        Packet::Pixel(x) => vec![0xA200 | x.id as u16, ((x.last as u16) << 15) | x.index, x.value],
        Packet::Status(_) => unreachable!(),
    }
}

fn packet() -> impl Strategy<Value = Packet> {
    prop_oneof![
        (any::<u8>(), 0u8..16, 0u64..1 << 48, any::<u32>(), 0u16..16384, 0u16..16384, 0u16..32768, 0u16..32768)
            .prop_map(|(id, flags, sw, sv, pmin, pmax, count, nabove)| {
                Packet::Result(ResultRecord {
                    id,
                    flags,
                    sw,
                    sv,
                    pmin,
                    pmax,
                    count,
                    nabove,
                    refine: Default::default(),
                })
            }),
        (any::<u8>(), any::<bool>(), 0u16..16384, 0u16..16384)
            .prop_map(|(id, last, index, value)| Packet::Pixel(Pixel { id, last, index, value })),
    ]
}

proptest! {
    /// Any sequence of legal packets, in any chunking, decodes to itself.
    #[test]
    fn any_packet_stream_in_any_chunking_round_trips(ps in prop::collection::vec(packet(), 1..40), cut in 1usize..23) {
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
