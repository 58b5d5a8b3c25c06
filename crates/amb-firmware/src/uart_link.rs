//! [`PlantLink`] over a [`SerialPort`]: every item a COBS packet
//! (`amb_signals::serial`), the frames as the CAN link sends them. The
//! plant's end is `amb_link::serial` on the host.
use amb_signals::can::CanId;
use amb_signals::serial::{self, kind, Deframer, StepStats, MAX_PACKET};

use crate::hw::{Incoming, PlantLink, SerialPort};

/// The plant link on a UART.
pub struct UartLink<S: SerialPort> {
    port: S,
    deframer: Deframer,
    /// Packets of a kind the firmware does not take.
    ignored: u32,
}

impl<S: SerialPort> UartLink<S> {
    /// The link on `port`.
    pub fn new(port: S) -> Self {
        Self {
            port,
            deframer: Deframer::new(),
            ignored: 0,
        }
    }

    /// The port (to clear its interrupt between drains).
    pub fn port(&mut self) -> &mut S {
        &mut self.port
    }

    fn send_packet(&mut self, p: &[u8]) {
        let mut out = [0u8; serial::MAX_WIRE];
        if let Some(n) = serial::encode(p, &mut out) {
            self.port.write_all(&out[..n]);
        }
    }
}

impl<S: SerialPort> PlantLink for UartLink<S> {
    fn next<'b>(&mut self, buf: &'b mut [u8; MAX_PACKET]) -> Option<Incoming<'b>> {
        while let Some(b) = self.port.read() {
            let Some(p) = self.deframer.push(b) else {
                continue;
            };
            let n = p.len();
            buf[..n].copy_from_slice(p);
            match buf[..n].first() {
                Some(&kind::PARAMS) => return Some(Incoming::Params(&buf[1..n])),
                Some(&kind::FRAME) => match serial::frame_of(&buf[..n]) {
                    Some((id, _)) => return Some(Incoming::Frame(id, &buf[5..n])),
                    None => self.ignored += 1,
                },
                _ => self.ignored += 1,
            }
        }
        None
    }

    fn send_frame(&mut self, id: CanId, data: &[u8]) {
        let mut out = [0u8; 80];
        let n = serial::encode_frame(id, data, &mut out);
        self.port.write_all(&out[..n]);
    }

    fn answer_params(&mut self, status: u8) {
        self.send_packet(&[kind::PARAMS_ACK, status]);
    }

    fn report(&mut self, stats: &StepStats) {
        self.send_packet(&stats.to_packet());
    }

    fn malformed(&self) -> u32 {
        let m = self.deframer.stats().malformed + u64::from(self.ignored);
        m.min(u64::from(u32::MAX)) as u32
    }
}
