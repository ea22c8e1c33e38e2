//! [`HostLink`]: the client API over a [`Transport`]: submit tasks, write registers, read results, pixel lines
//! and status.

use std::collections::VecDeque;
use std::time::Duration;

use scan_iface::{BeamPlanner, HwTask, Pixel, ResultRecord, ScanTask, TaskError, XfRegs, DELAY_MAX, REG_DELAY};
use scan_iface::{RefineConfig, MODE_IMAGE, REG_ERR_CLEAR, REG_REF_CFG};
use thiserror::Error;

use crate::proto::{self, DecodeError, EncodeError, Packet, Status};
use crate::transport::{Transport, TransportError, Wait};

/// Everything that can go wrong on the host side.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HostError {
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error(transparent)]
    Encode(#[from] EncodeError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// STATUS replies carry a sequence number; one was lost or repeated.
    #[error("STATUS sequence number {got}, expected {expected} (a reply was lost or repeated)")]
    StatusSequence { expected: u8, got: u8 },
    /// A STATUS (or a CAN_STATUS, which this link never asks for) arrived that no request asked for.
    #[error("unsolicited STATUS / CAN_STATUS packet (sequence {seq})")]
    UnexpectedStatus { seq: u8 },
    #[error("timed out after {waited:?} waiting for {what}")]
    Timeout { what: &'static str, waited: Duration },
    /// The receive queues hold `limit` packets nobody took; reception pauses (nothing is dropped: the bytes
    /// stay in the transport, the FPGA side backs up).
    #[error("receive queue full ({limit} packets not taken); take results/pixels before polling again")]
    QueueFull { limit: usize },
    /// A setting of the link; names the field and its allowed range.
    #[error("host link setting `{field}` = {value} is out of range: allowed {allowed}")]
    Setting { field: &'static str, value: String, allowed: &'static str },
}

fn setting(field: &'static str, value: impl std::fmt::Display, allowed: &'static str) -> HostError {
    HostError::Setting { field, value: value.to_string(), allowed }
}

/// One scanned line of pixels (an IMAGE task), indexed by pixel number.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PixelLine {
    pub id: u8,
    /// N values; a pixel that never arrived is 0 and `false` in `present`.
    pub values: Vec<u16>,
    pub present: Vec<bool>,
    /// Pixels that never arrived (the core's PIXDROP rule, SPEC section 6).
    pub missing: usize,
    /// The line's `last` pixel arrived.
    pub complete: bool,
}

/// How [`HostLink::scan_lines`] decides that the last line is over when its `last` pixel was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScanOptions {
    /// Give up after this long (transport time).
    pub timeout: Duration,
    /// With the core not busy (STATUS), no packet for this long ends the scan. Far longer than the core's
    /// 16-pixel FIFO takes to drain (about 4 us at 6 cycles per pixel).
    pub quiet: Duration,
    /// Each receive waits at most this long (transport time).
    pub slice: Duration,
}

impl Default for ScanOptions {
    fn default() -> Self {
        ScanOptions {
            timeout: Duration::from_secs(2),
            quiet: Duration::from_micros(100),
            slice: Duration::from_micros(2),
        }
    }
}

/// The host side of the board: encodes tasks, register writes and status requests onto EP2, decodes EP6 into
/// queues of results, pixels and status replies.
///
/// Tasks go through a [`BeamPlanner`] ([`HostLink::submit`]), so an invalid task never reaches the wire; tasks
/// planned elsewhere (the firmware's own planner) go through [`HostLink::submit_planned`], which checks every
/// field against the core's legal range and the packet bits ([`proto::check_task`]).
pub struct HostLink<T: Transport> {
    t: T,
    dec: proto::Decoder,
    planner: BeamPlanner,
    out: Vec<u8>,
    results: VecDeque<ResultRecord>,
    pixels: VecDeque<Pixel>,
    statuses: VecDeque<Status>,
    last_status: Option<Status>,
    next_seq: Option<u8>,
    status_outstanding: u32,
    queue_limit: usize,
    /// Transport time of the last packet received.
    last_rx: Duration,
    packets: u64,
    buf: Vec<u8>,
}

impl<T: Transport> HostLink<T> {
    pub fn new(t: T) -> HostLink<T> {
        HostLink {
            t,
            dec: proto::Decoder::new(),
            planner: BeamPlanner::new(),
            out: Vec::with_capacity(64),
            results: VecDeque::new(),
            pixels: VecDeque::new(),
            statuses: VecDeque::new(),
            last_status: None,
            next_seq: None,
            status_outstanding: 0,
            queue_limit: 1 << 22,
            last_rx: Duration::ZERO,
            packets: 0,
            buf: vec![0; 4096],
        }
    }

    pub fn transport(&self) -> &T {
        &self.t
    }
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.t
    }
    pub fn into_transport(self) -> T {
        self.t
    }

    /// Largest number of packets held in the receive queues (default 4 Mi), 1 ..= 2^26.
    pub fn set_queue_limit(&mut self, limit: usize) -> Result<(), HostError> {
        if !(1..=1 << 26).contains(&limit) {
            return Err(setting("queue_limit", limit, "1 ..= 67108864 packets"));
        }
        self.queue_limit = limit;
        Ok(())
    }

    /// The planner that tracks where the beam will be after the submitted tasks.
    pub fn planner(&self) -> &BeamPlanner {
        &self.planner
    }

    fn send_words(&mut self, words: &[u16]) -> Result<(), HostError> {
        self.out.clear();
        proto::words_to_bytes(words, &mut self.out);
        self.t.send(&self.out)?;
        Ok(())
    }

    /// Plan `task` from where the beam will be (continue tasks included) and send it. Returns the raw fields
    /// that went on the wire.
    pub fn submit(&mut self, task: &ScanTask) -> Result<HwTask, HostError> {
        let hw = self.planner.plan(task)?;
        let words = proto::encode_task(&hw)?;
        self.send_words(&words)?;
        Ok(hw)
    }

    /// Send a task planned by another [`BeamPlanner`] (e.g. the firmware's raster plan), after checking every
    /// field ([`proto::check_task`]). The link's own planner does not follow such tasks.
    pub fn submit_planned(&mut self, hw: &HwTask) -> Result<(), HostError> {
        let words = proto::encode_task(hw)?;
        self.send_words(&words)
    }

    /// A raw register write (SPEC section 8 addresses 0 ..= 15).
    pub fn write_reg(&mut self, addr: u8, data: u32) -> Result<(), HostError> {
        let words = proto::encode_reg_write(addr, data)?;
        self.send_words(&words)
    }

    /// Program the beam-delay register D (0 ..= 63). On the board, D = loop delay pin to pin + the STATUS
    /// packet's `pin_latency`.
    pub fn set_delay(&mut self, d: u32) -> Result<(), HostError> {
        if d > DELAY_MAX as u32 {
            return Err(setting("delay", d, "0 ..= 63 cycles"));
        }
        self.write_reg(REG_DELAY, d)
    }

    /// Clear sticky error flags (SPEC section 8 ERR_CLEAR: a mask of bits 0 ..= 4).
    pub fn clear_errors(&mut self, mask: u32) -> Result<(), HostError> {
        if mask > 0x1f {
            return Err(setting("err clear mask", format!("{mask:#x}"), "0 ..= 0x1f"));
        }
        self.write_reg(REG_ERR_CLEAR, mask)
    }

    /// Write and commit the beam transform (section 12), and plan later tasks through it.
    pub fn set_transform(&mut self, xf: &XfRegs) -> Result<(), HostError> {
        for (addr, data) in xf.writes() {
            self.write_reg(addr, data)?;
        }
        self.planner.set_transform(*xf);
        Ok(())
    }

    /// Program the refinement unit (SPEC section 14) over REG_WRITE packets 0xE, 0xF, 0xD: the template from
    /// entry 0 (`REF_TADDR`, 256 x `REF_TDATA`), then `REF_CFG` with EN = 1, K and B ([`RefineConfig::writes`]).
    /// The core refuses each of these writes while it is busy (a CFGERR event, STATUS p4): send them with no
    /// line in flight, e.g. before the first task or after a [`HostLink::status`] that says not busy. From then
    /// on every TRACK record with A >= K carries the sums (`ResultRecord::refine`, `ok` set).
    pub fn set_refine(&mut self, cfg: &RefineConfig) -> Result<(), HostError> {
        for (addr, data) in cfg.writes() {
            self.write_reg(addr, data)?;
        }
        Ok(())
    }

    /// Turn the refinement unit off (`REF_CFG` EN = 0, K and B of `cfg` kept; the template stays loaded).
    pub fn disable_refine(&mut self, cfg: &RefineConfig) -> Result<(), HostError> {
        self.write_reg(REG_REF_CFG, cfg.cfg_word(false))
    }

    /// Ask for one STATUS packet (answered after every word sent before it was processed).
    pub fn request_status(&mut self) -> Result<(), HostError> {
        self.send_words(&proto::encode_status_req())?;
        self.status_outstanding += 1;
        Ok(())
    }

    /// STATUS requests not answered yet.
    pub fn status_outstanding(&self) -> u32 {
        self.status_outstanding
    }

    /// The transport's clock.
    pub fn now(&self) -> Duration {
        self.t.now()
    }

    fn queued(&self) -> usize {
        self.results.len() + self.pixels.len() + self.statuses.len()
    }

    /// Decode what the decoder holds into the queues.
    fn drain_decoder(&mut self) -> Result<usize, HostError> {
        let mut n = 0;
        while self.queued() < self.queue_limit {
            let Some(p) = self.dec.next_packet() else { break };
            match p? {
                Packet::Result(r) => self.results.push_back(r),
                Packet::Pixel(p) => self.pixels.push_back(p),
                Packet::Status(s) => {
                    if self.status_outstanding == 0 {
                        return Err(HostError::UnexpectedStatus { seq: s.seq });
                    }
                    self.status_outstanding -= 1;
                    if let Some(e) = self.next_seq {
                        if s.seq != e {
                            self.next_seq = Some(s.seq.wrapping_add(1));
                            return Err(HostError::StatusSequence { expected: e, got: s.seq });
                        }
                    }
                    self.next_seq = Some(s.seq.wrapping_add(1));
                    self.last_status = Some(s);
                    self.statuses.push_back(s);
                }
                // This link never sends CAN_STATUS_REQ (the firmware's CAN path is board-sim's / the node's).
                Packet::CanStatus(c) => return Err(HostError::UnexpectedStatus { seq: c.seq }),
            }
            n += 1;
            self.packets += 1;
        }
        Ok(n)
    }

    /// Receive once (waiting as `wait` says) and decode. Returns the number of packets decoded.
    pub fn poll(&mut self, wait: Wait) -> Result<usize, HostError> {
        let mut n = self.drain_decoder()?;
        if self.queued() >= self.queue_limit {
            return Err(HostError::QueueFull { limit: self.queue_limit });
        }
        // Never hold more than one receive buffer of undecoded bytes beyond a packet.
        let got = self.t.recv(&mut self.buf, wait)?;
        if got > 0 {
            self.dec.push(&self.buf[..got]);
            n += self.drain_decoder()?;
        }
        if n > 0 {
            self.last_rx = self.t.now();
        }
        Ok(n)
    }

    /// Packets decoded since the link was made.
    pub fn packets(&self) -> u64 {
        self.packets
    }
    /// Transport time of the last received packet.
    pub fn last_rx(&self) -> Duration {
        self.last_rx
    }
    /// Received bytes not yet decoded (part of a packet).
    pub fn pending_bytes(&self) -> usize {
        self.dec.pending_bytes()
    }

    pub fn take_result(&mut self) -> Option<ResultRecord> {
        self.results.pop_front()
    }
    pub fn take_pixel(&mut self) -> Option<Pixel> {
        self.pixels.pop_front()
    }
    pub fn take_status(&mut self) -> Option<Status> {
        self.statuses.pop_front()
    }
    /// The newest STATUS received (also when taken from the queue).
    pub fn last_status(&self) -> Option<Status> {
        self.last_status
    }

    fn wait_until(
        &mut self,
        what: &'static str,
        timeout: Duration,
        slice: Duration,
        done: &mut dyn FnMut(&mut Self) -> bool,
    ) -> Result<(), HostError> {
        let t0 = self.t.now();
        while !done(self) {
            let waited = self.t.now().saturating_sub(t0);
            if waited >= timeout {
                return Err(HostError::Timeout { what, waited });
            }
            self.poll(Wait::Timeout(slice.min(timeout - waited)))?;
        }
        Ok(())
    }

    /// Request a STATUS and wait for its reply (results and pixels that arrive meanwhile stay queued).
    pub fn status(&mut self, timeout: Duration) -> Result<Status, HostError> {
        self.request_status()?;
        let mut got = None;
        self.wait_until("a STATUS reply", timeout, Duration::from_micros(2), &mut |l| {
            if l.status_outstanding == 0 {
                got = l.statuses.pop_back();
            }
            got.is_some()
        })?;
        Ok(got.expect("the wait ends with the reply"))
    }

    /// Wait for `n` result records (in the order the core produced them).
    pub fn read_results(&mut self, n: usize, timeout: Duration) -> Result<Vec<ResultRecord>, HostError> {
        let mut out = Vec::with_capacity(n);
        self.wait_until("result records", timeout, Duration::from_micros(2), &mut |l| {
            while out.len() < n {
                match l.results.pop_front() {
                    Some(r) => out.push(r),
                    None => break,
                }
            }
            out.len() == n
        })?;
        Ok(out)
    }

    /// Submit IMAGE rows (planned, see [`HostLink::submit_planned`]) and collect their pixel lines. Pixels are
    /// matched to rows in order (the core executes tasks and streams pixels in FIFO order) by the task id;
    /// a row is over at its `last` pixel or at the first pixel of a later row. When the last row's `last` pixel
    /// was dropped (PIXDROP), the scan ends when STATUS says the core is idle and nothing arrived for
    /// `opts.quiet`. Result records of TRACK|IMAGE rows stay queued ([`HostLink::take_result`]).
    pub fn scan_lines(&mut self, rows: &[HwTask], opts: &ScanOptions) -> Result<Vec<PixelLine>, HostError> {
        if let Some((k, r)) = rows.iter().enumerate().find(|(_, r)| r.mode & MODE_IMAGE == 0) {
            return Err(setting("rows[].mode", format!("row {k}: {}", r.mode), "IMAGE set (2 or 3)"));
        }
        for r in rows {
            proto::check_task(r)?;
        }
        let mut lines: Vec<PixelLine> = rows
            .iter()
            .map(|r| PixelLine {
                id: r.id,
                values: vec![0; r.n as usize],
                present: vec![false; r.n as usize],
                missing: r.n as usize,
                complete: false,
            })
            .collect();
        for r in rows {
            self.submit_planned(r)?;
        }
        let mut cur = 0usize;
        let mut idle_seen = false;
        let t0 = self.t.now();
        while cur < lines.len() {
            while let Some(p) = self.pixels.pop_front() {
                // The row this pixel belongs to: the current one or a later one with its id.
                let Some(k) = (cur..lines.len()).find(|&k| lines[k].id == p.id) else {
                    return Err(HostError::Decode(DecodeError {
                        offset: self.dec.bytes_seen(),
                        field: "PIXEL tag (task id)",
                        value: p.id as u16,
                        allowed: "the id of the current or a later submitted row",
                    }));
                };
                cur = k;
                let line = &mut lines[k];
                let i = p.index as usize;
                if i >= line.values.len() || line.present[i] {
                    return Err(HostError::Decode(DecodeError {
                        offset: self.dec.bytes_seen(),
                        field: "PIXEL index",
                        value: p.index,
                        allowed: "a new pixel index below the row's N",
                    }));
                }
                line.values[i] = p.value;
                line.present[i] = true;
                line.missing -= 1;
                if p.last {
                    line.complete = true;
                    cur = k + 1;
                }
            }
            if cur >= lines.len() {
                break;
            }
            let now = self.t.now();
            if now.saturating_sub(t0) >= opts.timeout {
                return Err(HostError::Timeout { what: "the pixel lines of the submitted rows", waited: now - t0 });
            }
            // The last rows' `last` pixels may have been dropped: ask whether the core is idle.
            if self.status_outstanding == 0 {
                if idle_seen && now.saturating_sub(self.last_rx) >= opts.quiet {
                    break;
                }
                if let Some(s) = self.statuses.pop_back() {
                    idle_seen = !s.busy;
                    self.statuses.clear();
                }
                if now.saturating_sub(self.last_rx) >= opts.quiet {
                    self.request_status()?;
                }
            }
            self.poll(Wait::Timeout(opts.slice))?;
        }
        Ok(lines)
    }
}
