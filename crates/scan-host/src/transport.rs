//! The byte pipe under [`crate::HostLink`]: EP2 OUT (host -> FPGA) and EP6 IN (FPGA -> host).

use std::time::Duration;

use thiserror::Error;

/// How long [`Transport::recv`] may wait for the first byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wait {
    /// Return what has arrived, possibly nothing; never block (a co-simulation does not advance its clock).
    Poll,
    /// Wait at most this long for at least one byte. For a co-simulation transport this is simulated time
    /// (40 ns per board clock), for USB wall time.
    Timeout(Duration),
}

/// Why a transport failed. A timeout with nothing received is not an error: `recv` returns 0.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum TransportError {
    /// The device (or the simulated board) is gone or was never opened.
    #[error("transport disconnected: {0}")]
    Disconnected(String),
    /// The OUT side did not take the bytes within its bound (the FPGA stopped reading EP2).
    #[error("transport send stalled: {sent} of {len} bytes taken within {waited:?}")]
    SendStalled { sent: usize, len: usize, waited: Duration },
    /// A USB error from libusb (text of the rusb error, with the endpoint).
    #[error("USB error on endpoint {endpoint:#04x}: {message}")]
    Usb { endpoint: u8, message: String },
    /// A setting of the transport; names the field and the allowed range.
    #[error("transport setting `{field}` = {value} is out of range: allowed {allowed}")]
    Setting { field: &'static str, value: String, allowed: &'static str },
    /// The co-simulation found the board's core diverging from its golden model, or the board model failed.
    #[error("co-simulation: {0}")]
    Cosim(String),
}

/// A bidirectional byte pipe to the board's FX2 endpoints.
pub trait Transport {
    /// Queue `bytes` for EP2 OUT, in order. Bytes are never dropped: an error says how many were taken.
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
    /// Move received EP6 IN bytes into `buf` (at most `buf.len()`), waiting as `wait` says; returns how many.
    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<usize, TransportError>;
    /// The transport's clock: simulated time for a co-simulation (40 ns per board clock), wall time since the
    /// transport was opened for USB.
    fn now(&self) -> Duration;
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        (**self).send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<usize, TransportError> {
        (**self).recv(buf, wait)
    }
    fn now(&self) -> Duration {
        (**self).now()
    }
}

/// Fault injection for tests of the decoder and of the checks above it: flips bits of chosen bytes of the
/// received stream (offsets counted from the first byte received through this wrapper).
pub struct Corrupt<T> {
    pub inner: T,
    /// (stream offset, XOR mask), applied once each.
    faults: Vec<(u64, u8)>,
    received: u64,
}

impl<T> Corrupt<T> {
    pub fn new(inner: T, faults: Vec<(u64, u8)>) -> Corrupt<T> {
        Corrupt { inner, faults, received: 0 }
    }
    /// Faults not yet applied (their offset was not reached).
    pub fn pending_faults(&self) -> usize {
        self.faults.len()
    }
}

impl<T: Transport> Transport for Corrupt<T> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.inner.send(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<usize, TransportError> {
        let n = self.inner.recv(buf, wait)?;
        let (a, b) = (self.received, self.received + n as u64);
        self.faults.retain(|&(off, mask)| {
            if off >= a && off < b {
                buf[(off - a) as usize] ^= mask;
                false
            } else {
                true
            }
        });
        self.received = b;
        Ok(n)
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
}
