//! The USB transport (cargo feature `usb`): bulk transfers through `rusb` (libusb, vendored: no system libusb
//! needed) to an FX2 running slave-FIFO firmware with EP2 OUT and EP6 IN (rtl/board/README.md, "What talks to
//! what").
//!
//! **Untested on hardware.** No XEM3010 and no FX2 firmware of this project exist here; this code compiles in CI
//! (`cargo check -p scan-host --features usb`) and follows libusb's documented bulk-transfer semantics, nothing
//! more. What it assumes of the firmware: the device enumerates with [`UsbConfig::vid`]/[`UsbConfig::pid`],
//! interface [`UsbConfig::interface`] holds bulk endpoints [`UsbConfig::ep_out`] and [`UsbConfig::ep_in`], EP6 is
//! AUTOIN with 512-byte packets (a short packet is committed by the FPGA's PKTEND after 10 us idle), and the
//! 16-bit words are little-endian on the wire.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use rusb::{Context, DeviceHandle, UsbContext};

use crate::transport::{Transport, TransportError, Wait};

/// Which device and endpoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UsbConfig {
    /// Default 0x04B4 (Cypress), the FX2's own ID before firmware sets another.
    pub vid: u16,
    /// Default 0x8613 (CY7C68013A default).
    pub pid: u16,
    pub interface: u8,
    /// Bulk OUT endpoint address (host -> FPGA), default 0x02 (EP2 OUT). Bit 7 must be 0.
    pub ep_out: u8,
    /// Bulk IN endpoint address (FPGA -> host), default 0x86 (EP6 IN). Bit 7 must be 1.
    pub ep_in: u8,
    /// Largest time one OUT transfer may take before [`TransportError::SendStalled`] (1 ms ..= 60 s).
    pub send_timeout: Duration,
}

impl Default for UsbConfig {
    fn default() -> Self {
        UsbConfig {
            vid: 0x04b4,
            pid: 0x8613,
            interface: 0,
            ep_out: 0x02,
            ep_in: 0x86,
            send_timeout: Duration::from_secs(1),
        }
    }
}

impl UsbConfig {
    pub fn validate(&self) -> Result<(), TransportError> {
        let bad = |field, value: String, allowed| Err(TransportError::Setting { field, value, allowed });
        if self.ep_out & 0x80 != 0 || self.ep_out & 0x0f == 0 {
            return bad("ep_out", format!("{:#04x}", self.ep_out), "an OUT endpoint address 0x01 ..= 0x0f");
        }
        if self.ep_in & 0x80 == 0 || self.ep_in & 0x0f == 0 || self.ep_in & 0x70 != 0 {
            return bad("ep_in", format!("{:#04x}", self.ep_in), "an IN endpoint address 0x81 ..= 0x8f");
        }
        if self.send_timeout < Duration::from_millis(1) || self.send_timeout > Duration::from_secs(60) {
            return bad("send_timeout", format!("{:?}", self.send_timeout), "1 ms ..= 60 s");
        }
        Ok(())
    }
}

/// IN transfers are read in multiples of the 512-byte packet, so libusb never sees a packet larger than the
/// buffer (an overflow error).
const IN_CHUNK: usize = 16 * 512;
/// Shortest libusb timeout (a 0 timeout means "forever" to libusb): what [`Wait::Poll`] waits.
const POLL_TIMEOUT: Duration = Duration::from_millis(1);

/// A claimed FX2 interface.
pub struct UsbTransport {
    handle: DeviceHandle<Context>,
    cfg: UsbConfig,
    rx: VecDeque<u8>,
    chunk: Vec<u8>,
    opened: Instant,
}

fn usb_err(endpoint: u8, e: rusb::Error) -> TransportError {
    match e {
        rusb::Error::NoDevice | rusb::Error::NotFound => {
            TransportError::Disconnected(format!("{e} (endpoint {endpoint:#04x})"))
        }
        _ => TransportError::Usb { endpoint, message: e.to_string() },
    }
}

impl UsbTransport {
    /// Open the first device with the configured VID/PID and claim its interface.
    pub fn open(cfg: UsbConfig) -> Result<UsbTransport, TransportError> {
        cfg.validate()?;
        let ctx = Context::new().map_err(|e| usb_err(0, e))?;
        let handle = ctx.open_device_with_vid_pid(cfg.vid, cfg.pid).ok_or_else(|| {
            TransportError::Disconnected(format!(
                "no USB device {:04x}:{:04x} found (or no permission)",
                cfg.vid, cfg.pid
            ))
        })?;
        // Not every platform supports detaching a kernel driver; where it does not, claiming may still work.
        let _ = handle.set_auto_detach_kernel_driver(true);
        handle.claim_interface(cfg.interface).map_err(|e| usb_err(0, e))?;
        Ok(UsbTransport { handle, cfg, rx: VecDeque::new(), chunk: vec![0; IN_CHUNK], opened: Instant::now() })
    }

    pub fn config(&self) -> &UsbConfig {
        &self.cfg
    }

    fn read_once(&mut self, timeout: Duration) -> Result<usize, TransportError> {
        match self.handle.read_bulk(self.cfg.ep_in, &mut self.chunk, timeout.max(POLL_TIMEOUT)) {
            Ok(n) => {
                self.rx.extend(&self.chunk[..n]);
                Ok(n)
            }
            Err(rusb::Error::Timeout) => Ok(0),
            Err(e) => Err(usb_err(self.cfg.ep_in, e)),
        }
    }
}

impl Transport for UsbTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let t0 = Instant::now();
        let mut sent = 0;
        while sent < bytes.len() {
            let left = self.cfg.send_timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                return Err(TransportError::SendStalled { sent, len: bytes.len(), waited: t0.elapsed() });
            }
            match self.handle.write_bulk(self.cfg.ep_out, &bytes[sent..], left.max(POLL_TIMEOUT)) {
                Ok(n) => sent += n,
                Err(rusb::Error::Timeout) => {
                    return Err(TransportError::SendStalled { sent, len: bytes.len(), waited: t0.elapsed() })
                }
                Err(e) => return Err(usb_err(self.cfg.ep_out, e)),
            }
        }
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<usize, TransportError> {
        if self.rx.is_empty() {
            let timeout = match wait {
                Wait::Poll => POLL_TIMEOUT,
                Wait::Timeout(d) => d,
            };
            self.read_once(timeout)?;
        }
        let n = buf.len().min(self.rx.len());
        for (b, v) in buf.iter_mut().zip(self.rx.drain(..n)) {
            *b = v;
        }
        Ok(n)
    }

    fn now(&self) -> Duration {
        self.opened.elapsed()
    }
}

impl Drop for UsbTransport {
    fn drop(&mut self) {
        let _ = self.handle.release_interface(self.cfg.interface);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoint_settings_are_checked() {
        assert!(UsbConfig::default().validate().is_ok());
        for (c, field) in [
            (UsbConfig { ep_out: 0x82, ..UsbConfig::default() }, "ep_out"),
            (UsbConfig { ep_in: 0x06, ..UsbConfig::default() }, "ep_in"),
            (UsbConfig { send_timeout: Duration::ZERO, ..UsbConfig::default() }, "send_timeout"),
        ] {
            match c.validate() {
                Err(TransportError::Setting { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }
}
