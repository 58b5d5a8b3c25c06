//! The processor-in-the-loop link: the CAN FD frames of the CAN link, with
//! their E2E protection, over a byte stream ([`amb_signals::serial`]:
//! COBS packets), here the Unix socket QEMU binds an emulated UART to
//! (`-serial unix:PATH`). The firmware (`crates/amb-firmware`) is the other
//! end.
//!
//! Before a run the plant downloads the controller's parameters
//! ([`SerialEnd::download`]); after the END sample the firmware sends its
//! step statistics ([`SerialEnd::await_step_stats`]). A peer that closes the
//! stream (QEMU killed) leaves this end silent, not failed: the plant's
//! watchdog sees the silence as it sees a dead controller process.
use std::io::{self, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::time::{Duration, Instant};

use amb_signals::can::{CanLayout, CanMessage, Decoded, Decoder, Encoder};
use amb_signals::serial::{self, kind, Deframer, StepStats};

use crate::faults::TxFaults;
use crate::{end_aliases, Endpoint, LinkError, LinkStats};

/// The frames' layout: the CAN FD preset (one frame per message).
pub const LAYOUT: CanLayout = CanLayout::FD;

/// One end of a serial link: sends `Tx`, receives `Rx`.
pub struct SerialEnd<Tx: CanMessage, Rx: CanMessage> {
    stream: UnixStream,
    what: String,
    enc: Encoder<Tx>,
    dec: Decoder<Rx>,
    deframer: Deframer,
    buf: Box<[u8; 4096]>,
    at: usize,
    len: usize,
    sent: u64,
    received: u64,
    overflow_dropped: u64,
    /// Packets that are not frames (and not the ones this end waits for).
    other_packets: u64,
    closed: bool,
    faults: TxFaults,
    ack: Option<u8>,
    stats: Option<StepStats>,
}

end_aliases!(SerialEnd: SerialPlantEnd, SerialCtrlEnd);

/// What [`SerialEnd::download`] can meet.
#[derive(Debug, thiserror::Error)]
pub enum DownloadError {
    /// The transport failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// No answer within the time allowed.
    #[error("the firmware did not answer the parameter download within {0:.1} s")]
    Timeout(f64),
    /// The firmware answered with a non-zero status.
    #[error("the firmware refused the parameters: status {0} ({1})")]
    Refused(u8, &'static str),
    /// The peer closed the stream.
    #[error("the firmware's end closed the stream")]
    Closed,
}

impl<Tx: CanMessage, Rx: CanMessage> SerialEnd<Tx, Rx> {
    /// An end on a connected stream; `what` names it in messages (`QEMU's
    /// UART0 at /tmp/...`).
    pub fn new(stream: UnixStream, what: &str) -> Result<Self, LinkError> {
        stream.set_nonblocking(true).map_err(|e| LinkError::Open {
            what: what.into(),
            reason: format!("setting it non-blocking: {e}"),
        })?;
        let bad = |e| LinkError::Open {
            what: what.into(),
            reason: format!("layout: {e}"),
        };
        Ok(Self {
            stream,
            what: what.into(),
            enc: Encoder::new(&LAYOUT).map_err(bad)?,
            dec: Decoder::new(&LAYOUT).map_err(bad)?,
            deframer: Deframer::new(),
            buf: Box::new([0; 4096]),
            at: 0,
            len: 0,
            sent: 0,
            received: 0,
            overflow_dropped: 0,
            other_packets: 0,
            closed: false,
            faults: TxFaults::NONE,
            ack: None,
            stats: None,
        })
    }

    /// True once the peer has closed the stream.
    pub fn peer_closed(&self) -> bool {
        self.closed
    }

    /// Sends the controller's parameters (`blob`, a postcard
    /// `ControllerParams`) and waits up to `timeout` for the firmware's
    /// answer.
    pub fn download(&mut self, blob: &[u8], timeout: Duration) -> Result<(), DownloadError> {
        let mut p = Vec::with_capacity(blob.len() + 1);
        p.push(kind::PARAMS);
        p.extend_from_slice(blob);
        self.write_packet(&p)?;
        self.ack = None;
        let end = Instant::now() + timeout;
        loop {
            // Frames met before the answer (none are expected) are decoded
            // and counted as usual, and dropped.
            let _ = self.next_message()?;
            if let Some(s) = self.ack.take() {
                return match s {
                    serial::params_status::OK => Ok(()),
                    serial::params_status::UNDECODABLE => Err(DownloadError::Refused(
                        s,
                        "the blob did not decode: an image built from other sources?",
                    )),
                    serial::params_status::REFUSED => {
                        Err(DownloadError::Refused(s, "a parameter is out of range"))
                    }
                    _ => Err(DownloadError::Refused(s, "unknown status")),
                };
            }
            if self.closed {
                return Err(DownloadError::Closed);
            }
            if Instant::now() >= end {
                return Err(DownloadError::Timeout(timeout.as_secs_f64()));
            }
            self.wait_readable(end)?;
        }
    }

    /// Waits until `deadline` for the step statistics the firmware sends
    /// after the END sample.
    pub fn await_step_stats(&mut self, deadline: Instant) -> Result<Option<StepStats>, LinkError> {
        while !self.closed && Instant::now() < deadline {
            let m = self.next_message()?;
            if self.stats.is_some() {
                break;
            }
            if m.is_none() {
                self.wait_readable(deadline)?;
            }
        }
        Ok(self.stats)
    }

    fn write_packet(&mut self, p: &[u8]) -> Result<(), LinkError> {
        let mut out = vec![0u8; p.len() + p.len() / 254 + 2];
        let n = serial::encode(p, &mut out).expect("sized for the packet");
        self.write_bytes(&out[..n]).map(|_| ())
    }

    /// Writes `bytes` whole: `Ok(false)` when nothing could be written
    /// (the peer's buffer is full: the message is dropped and counted). A
    /// packet begun is finished, waiting up to 10 ms, so the stream never
    /// carries half a packet; a peer that takes nothing for that long is
    /// past saving.
    fn write_bytes(&mut self, bytes: &[u8]) -> Result<bool, LinkError> {
        let mut done = 0;
        let mut until = None;
        while done < bytes.len() {
            match self.stream.write(&bytes[done..]) {
                Ok(n) => done += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    if done == 0 {
                        return Ok(false);
                    }
                    let u =
                        *until.get_or_insert_with(|| Instant::now() + Duration::from_millis(10));
                    if Instant::now() >= u {
                        return Err(LinkError::Send(format!(
                            "{}: the peer took no byte for 10 ms in mid-packet",
                            self.what
                        )));
                    }
                    std::thread::yield_now();
                }
                // The peer has gone (QEMU killed): what is sent is lost, as
                // on a bus with nobody listening; the silence is the
                // plant's to judge.
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::BrokenPipe | io::ErrorKind::ConnectionReset
                    ) =>
                {
                    self.closed = true;
                    return Ok(false);
                }
                Err(e) => return Err(LinkError::Send(format!("{}: {e}", self.what))),
            }
        }
        Ok(true)
    }

    /// Reads what is waiting and returns the next valid message, handling
    /// the other packets on the way (`None` right after a download's
    /// answer).
    fn next_message(&mut self) -> Result<Option<Rx>, LinkError> {
        loop {
            while self.at < self.len {
                let b = self.buf[self.at];
                self.at += 1;
                let Some(p) = self.deframer.push(b) else {
                    continue;
                };
                match p.first() {
                    Some(&kind::FRAME) => {
                        let m = match serial::frame_of(p) {
                            Some((id, data)) => self.dec.feed(id, data, true),
                            None => {
                                self.other_packets += 1;
                                continue;
                            }
                        };
                        if let Decoded::Message(m) = m {
                            self.received += 1;
                            return Ok(Some(m));
                        }
                    }
                    // The answer to a download: stop here, so that the
                    // READY behind it stays for the handshake.
                    Some(&kind::PARAMS_ACK) if p.len() == 2 => {
                        self.ack = Some(p[1]);
                        return Ok(None);
                    }
                    Some(&kind::STATS) => match StepStats::from_packet(p) {
                        Some(s) => self.stats = Some(s),
                        None => self.other_packets += 1,
                    },
                    _ => self.other_packets += 1,
                }
            }
            if self.closed {
                return Ok(None);
            }
            match self.stream.read(&mut self.buf[..]) {
                Ok(0) => {
                    self.closed = true;
                    return Ok(None);
                }
                Ok(n) => {
                    self.at = 0;
                    self.len = n;
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) if e.kind() == io::ErrorKind::ConnectionReset => {
                    self.closed = true;
                    return Ok(None);
                }
                Err(e) => return Err(LinkError::Recv(format!("{}: {e}", self.what))),
            }
        }
    }

    /// Sleeps until the stream is readable or `deadline` (poll(2)).
    fn wait_readable(&self, deadline: Instant) -> Result<(), LinkError> {
        if self.closed {
            // Nothing will come: wait out the time as a silent peer would.
            std::thread::sleep(
                deadline
                    .saturating_duration_since(Instant::now())
                    .min(Duration::from_millis(1)),
            );
            return Ok(());
        }
        let left = deadline.saturating_duration_since(Instant::now());
        let ts = libc::timespec {
            tv_sec: left.as_secs() as libc::time_t,
            tv_nsec: left.subsec_nanos() as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd: self.stream.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if r < 0 {
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(LinkError::Recv(format!("{}: poll: {e}", self.what)));
            }
        }
        Ok(())
    }
}

impl<Tx: CanMessage, Rx: CanMessage> Endpoint for SerialEnd<Tx, Rx> {
    type Tx = Tx;
    type Rx = Rx;

    fn send(&mut self, msg: &Tx) -> Result<(), LinkError> {
        self.dec.set_tick_reference(msg.tick());
        let counter = self.enc.counter();
        let mut group = self.enc.encode(msg);
        for (k, f) in group.as_mut_slice().iter_mut().enumerate() {
            let len = f.payload().len();
            if !self.faults.pass(&mut f.data[..len]) {
                continue;
            }
            let mut out = [0u8; 80];
            let n = serial::encode_frame(f.id, f.payload(), &mut out);
            if !self.write_bytes(&out[..n])? {
                if !self.closed {
                    self.overflow_dropped += 1;
                }
                if k == 0 {
                    self.enc.set_counter(counter);
                }
                return Ok(());
            }
        }
        self.sent += 1;
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<Rx>, LinkError> {
        self.next_message()
    }

    fn recv_until(&mut self, deadline: Instant) -> Result<Option<Rx>, LinkError> {
        loop {
            if let Some(m) = self.next_message()? {
                return Ok(Some(m));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            self.wait_readable(deadline)?;
        }
    }

    fn stats(&self) -> LinkStats {
        let mut s = LinkStats::framed(
            self.sent,
            self.received,
            &self.dec.stats(),
            self.overflow_dropped,
            &self.faults,
        );
        // Broken COBS packets count with the wrong lengths, packets that
        // are not frames with the foreign traffic.
        s.rejected_length += self.deframer.stats().malformed;
        s.foreign_ignored += self.other_packets;
        s
    }

    fn name(&self) -> &'static str {
        "pil"
    }

    fn set_tx_faults(&mut self, f: TxFaults) -> Result<(), LinkError> {
        self.faults = f;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use amb_signals::{CurrentCommand, SensorSample};

    /// Both ends over a socket pair: messages arrive whole, in order; a
    /// corrupted byte costs one message, rejected and counted; a closed
    /// peer leaves the other end silent, not failed.
    #[test]
    fn messages_cross_a_socket_pair_and_a_corrupt_byte_is_rejected() {
        let (a, b) = UnixStream::pair().unwrap();
        let mut plant = SerialPlantEnd::new(a, "a").unwrap();
        let mut ctrl = SerialCtrlEnd::new(b, "b").unwrap();
        for k in 0..100u32 {
            let s = SensorSample {
                tick: k,
                flags: 0,
                adc_counts: [k as i16, -(k as i16), 0, 7, -1],
            };
            plant.send(&s).unwrap();
            let got = ctrl
                .recv_until(Instant::now() + Duration::from_secs(1))
                .unwrap()
                .unwrap();
            assert_eq!(got, s);
            let c = CurrentCommand {
                answers_tick: k,
                flags: 2,
                coil_counts: [k as u16; 10],
            };
            ctrl.send(&c).unwrap();
            let got = plant
                .recv_until(Instant::now() + Duration::from_secs(1))
                .unwrap()
                .unwrap();
            assert_eq!(got, c);
        }
        // A frame with one data byte flipped on the wire.
        let g = Encoder::<SensorSample>::new(&LAYOUT)
            .unwrap()
            .encode_with_counter(&SensorSample::default(), 3);
        let f = g.as_slice()[0];
        let mut data = f.data;
        data[4] ^= 0x10;
        let mut out = [0u8; 80];
        let n = serial::encode_frame(f.id, &data[..f.len as usize], &mut out);
        plant.write_bytes(&out[..n]).unwrap();
        assert_eq!(
            ctrl.recv_until(Instant::now() + Duration::from_millis(100))
                .unwrap(),
            None
        );
        assert_eq!(ctrl.stats().rejected_crc, 1);
        assert_eq!(ctrl.stats().received, 100);
        drop(plant);
        assert_eq!(ctrl.try_recv().unwrap(), None);
        assert!(ctrl.peer_closed());
        ctrl.send(&CurrentCommand::ready()).unwrap();
    }

    /// The firmware's answer to a download and its READY in one read: the
    /// download ends at the answer and the READY is the next message.
    #[test]
    fn a_ready_right_behind_the_download_answer_is_kept() {
        let (a, mut b) = UnixStream::pair().unwrap();
        let mut plant = SerialPlantEnd::new(a, "a").unwrap();
        let mut wire = vec![0u8; 16];
        let n = serial::encode(&[kind::PARAMS_ACK, serial::params_status::OK], &mut wire).unwrap();
        wire.truncate(n);
        let g = Encoder::<CurrentCommand>::new(&LAYOUT)
            .unwrap()
            .encode(&CurrentCommand::ready());
        let f = g.as_slice()[0];
        let mut out = [0u8; 80];
        let m = serial::encode_frame(f.id, f.payload(), &mut out);
        wire.extend_from_slice(&out[..m]);
        b.write_all(&wire).unwrap();
        plant.download(&[1, 2, 3], Duration::from_secs(1)).unwrap();
        let c = plant
            .recv_until(Instant::now() + Duration::from_secs(1))
            .unwrap();
        assert_eq!(c, Some(CurrentCommand::ready()));
    }
}
