//! XCP on CAN (classic and CAN FD): each command is one frame on the
//! master's id, each response, event and DTO one frame on the slave's id.
//! Classic frames carry up to 8 bytes; FD frames up to 64, padded to the
//! next valid data length (12, 16, 20, 24, 32, 48, 64) with zeros, as the
//! XCP-on-CAN FD rules allow.
//!
//! The bus has no connection: one master at a time is the protocol's
//! CONNECT/DISCONNECT; a master silent [`IDLE_TIMEOUT`] with no DAQ running
//! is let go. A full transmit queue loses the DTO (counted), never waits.
use std::io;
use std::time::{Duration, Instant};

use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, EmbeddedFrame, ExtendedId, Id, Socket,
    SocketOptions, StandardId,
};

use crate::slave::{Memory, Slave};

/// A connected master silent this long, with no DAQ running, is dropped.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(30);

/// The valid CAN FD data lengths.
const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// What the transport counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CanStats {
    /// Command frames received on the master's id.
    pub frames_in: u64,
    /// Frames sent.
    pub frames_out: u64,
    /// Frames on other ids (the loop's, another node's), ignored.
    pub foreign: u64,
    /// DTOs lost to a full transmit queue.
    pub dtos_dropped: u64,
    /// Sessions ended because the master fell silent.
    pub masters_lost: u64,
}

/// Which frames the slave sends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CanFrames {
    /// Classic CAN: up to 8 bytes.
    Classic,
    /// CAN FD: up to 64 bytes; `brs`: data phase at the data bit rate (as
    /// the loop's frames, the link file's `fd.bit_rate_switch`).
    Fd {
        /// Bit rate switch.
        brs: bool,
    },
}

/// The CAN side of one XCP slave.
pub struct CanTransport {
    sock: CanFdSocket,
    iface: String,
    cmd_id: Id,
    resp_id: Id,
    fd: bool,
    brs: bool,
    last_command: Instant,
    stats: CanStats,
    res: Vec<u8>,
}

/// A CAN id as socketcan's (bit 31 set: extended, pyxcp's convention).
pub fn socketcan_id(id: u32) -> Option<Id> {
    if id & 0x8000_0000 != 0 {
        ExtendedId::new(id & 0x1FFF_FFFF).map(Id::Extended)
    } else {
        StandardId::new(id as u16)
            .filter(|_| id <= 0x7FF)
            .map(Id::Standard)
    }
}

impl CanTransport {
    /// Opens `iface` for a slave answering `cmd_id` on `resp_id` with
    /// `frames`.
    pub fn open(iface: &str, cmd_id: u32, resp_id: u32, frames: CanFrames) -> io::Result<Self> {
        let (fd, brs) = match frames {
            CanFrames::Classic => (false, false),
            CanFrames::Fd { brs } => (true, brs),
        };
        let bad = |what: &str| io::Error::new(io::ErrorKind::InvalidInput, what.to_string());
        let cmd = socketcan_id(cmd_id).ok_or_else(|| bad("the XCP command id is out of range"))?;
        let resp =
            socketcan_id(resp_id).ok_or_else(|| bad("the XCP response id is out of range"))?;
        let sock = CanFdSocket::open(iface)?;
        sock.set_nonblocking(true)?;
        sock.set_error_filter_drop_all()?;
        sock.set_filter_accept_all()?;
        Ok(Self {
            sock,
            iface: iface.into(),
            cmd_id: cmd,
            resp_id: resp,
            fd,
            brs,
            last_command: Instant::now(),
            stats: CanStats::default(),
            res: Vec::with_capacity(64),
        })
    }

    /// The interface.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// What the transport counted.
    pub fn stats(&self) -> CanStats {
        self.stats
    }

    /// Handles every command frame waiting (never blocks); returns the
    /// commands handled.
    pub fn poll(&mut self, slave: &mut Slave, mem: &mut dyn Memory) -> io::Result<usize> {
        let mut handled = 0;
        for _ in 0..1024 {
            let frame = match self.sock.read_frame() {
                Ok(f) => f,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == io::ErrorKind::InvalidData => {
                    self.stats.foreign += 1;
                    continue;
                }
                Err(e) => return Err(e),
            };
            let (id, data): (Id, &[u8]) = match &frame {
                CanAnyFrame::Normal(f) => (f.id(), f.data()),
                CanAnyFrame::Fd(f) => (f.id(), f.data()),
                _ => {
                    self.stats.foreign += 1;
                    continue;
                }
            };
            if id != self.cmd_id || data.is_empty() {
                self.stats.foreign += 1;
                continue;
            }
            self.stats.frames_in += 1;
            self.last_command = Instant::now();
            let mut res = std::mem::take(&mut self.res);
            slave.command(data, mem, &mut res);
            handled += 1;
            if !res.is_empty() {
                // A response waits for room rather than being lost.
                self.send(&res, true);
            }
            self.res = res;
        }
        if slave.connected() && !slave.daq_running() && self.last_command.elapsed() > IDLE_TIMEOUT {
            self.stats.masters_lost += 1;
            slave.drop_session();
        }
        Ok(handled)
    }

    /// Sends one DTO at once (a full queue loses it, counted).
    pub fn send_dto(&mut self, dto: &[u8]) {
        if !self.send(dto, false) {
            self.stats.dtos_dropped += 1;
        }
    }

    /// Nothing is queued on CAN: each packet is a frame.
    pub fn flush(&mut self) {}

    fn send(&mut self, packet: &[u8], retry: bool) -> bool {
        let mut buf = [0u8; 64];
        let n = if self.fd {
            FD_LENGTHS
                .iter()
                .copied()
                .find(|&l| l >= packet.len())
                .unwrap_or(64)
        } else {
            packet.len().min(8)
        };
        let len = packet.len().min(n);
        buf[..len].copy_from_slice(&packet[..len]);
        for _ in 0..if retry { 100 } else { 1 } {
            let r = if self.fd {
                CanFdFrame::new(self.resp_id, &buf[..n]).map(|mut f| {
                    f.set_brs(self.brs);
                    self.sock.write_frame(&f)
                })
            } else {
                CanDataFrame::new(self.resp_id, &buf[..n]).map(|f| self.sock.write_frame(&f))
            };
            match r {
                Some(Ok(())) => {
                    self.stats.frames_out += 1;
                    return true;
                }
                Some(Err(e)) if e.kind() == io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_micros(100));
                }
                _ => return false,
            }
        }
        false
    }
}
