//! A small XCP master over UDP: enough to run one DAQ list against a slave
//! and count what arrives (`amb jitter --xcp` loads the loop with it). The
//! independent master of the tests is pyxcp.
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crate::proto::{cmd, pid, ErrCode};

/// Why a master's request failed.
#[derive(Debug, thiserror::Error)]
pub enum MasterError {
    /// The socket failed.
    #[error("XCP master: {0}")]
    Io(#[from] io::Error),
    /// No response within the timeout.
    #[error("XCP master: no response to command 0x{0:02X} within the timeout")]
    Timeout(u8),
    /// The slave answered with an error packet.
    #[error("XCP master: command 0x{cmd:02X} refused with error 0x{code:02X}")]
    Refused {
        /// The command.
        cmd: u8,
        /// The error code ([`ErrCode`] as a byte).
        code: u8,
    },
}

/// What a DAQ list delivered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DaqCount {
    /// DTOs received.
    pub dtos: u64,
    /// Samples (DTOs of the list's first ODT).
    pub samples: u64,
    /// Gaps in the transport's counter (messages lost on the way).
    pub ctr_gaps: u64,
}

/// A connected master.
pub struct UdpMaster {
    sock: UdpSocket,
    ctr: u16,
    max_dto: u16,
    timeout: Duration,
    last_ctr: Option<u16>,
    count: DaqCount,
    buf: Vec<u8>,
}

impl UdpMaster {
    /// Connects to the slave at `addr` (CONNECT), waiting `timeout` for
    /// each response.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, MasterError> {
        let sock = UdpSocket::bind(SocketAddr::new(
            if addr.is_ipv4() {
                [0, 0, 0, 0].into()
            } else {
                std::net::Ipv6Addr::UNSPECIFIED.into()
            },
            0,
        ))?;
        sock.connect(addr)?;
        let mut m = Self {
            sock,
            ctr: 0,
            max_dto: 0,
            timeout,
            last_ctr: None,
            count: DaqCount::default(),
            buf: vec![0; 65536],
        };
        let r = m.request(&[cmd::CONNECT, 0])?;
        m.max_dto = u16::from_le_bytes([r[4], r[5]]);
        Ok(m)
    }

    /// Sends `cto` and returns the positive response (DTOs arriving
    /// meanwhile are counted).
    pub fn request(&mut self, cto: &[u8]) -> Result<Vec<u8>, MasterError> {
        let mut msg = Vec::with_capacity(4 + cto.len());
        msg.extend_from_slice(&(cto.len() as u16).to_le_bytes());
        msg.extend_from_slice(&self.ctr.to_le_bytes());
        msg.extend_from_slice(cto);
        self.ctr = self.ctr.wrapping_add(1);
        self.sock.send(&msg)?;
        let until = Instant::now() + self.timeout;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(MasterError::Timeout(cto[0]));
            }
            if let Some(res) = self.receive(left)? {
                if res[0] == pid::ERR {
                    return Err(MasterError::Refused {
                        cmd: cto[0],
                        code: res.get(1).copied().unwrap_or(ErrCode::Generic as u8),
                    });
                }
                return Ok(res);
            }
        }
    }

    /// Receives one datagram (up to `wait`); counts its DTOs and returns
    /// the first response or error packet in it, if any.
    fn receive(&mut self, wait: Duration) -> Result<Option<Vec<u8>>, MasterError> {
        self.sock
            .set_read_timeout(Some(wait.max(Duration::from_micros(100))))?;
        let n = match self.sock.recv(&mut self.buf) {
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(None)
            }
            Err(e) => return Err(e.into()),
        };
        let mut res = None;
        let mut i = 0;
        while i + 4 <= n {
            let len = u16::from_le_bytes([self.buf[i], self.buf[i + 1]]) as usize;
            let ctr = u16::from_le_bytes([self.buf[i + 2], self.buf[i + 3]]);
            if len == 0 || i + 4 + len > n {
                break;
            }
            if let Some(last) = self.last_ctr {
                if ctr != last.wrapping_add(1) {
                    self.count.ctr_gaps += 1;
                }
            }
            self.last_ctr = Some(ctr);
            let p = &self.buf[i + 4..i + 4 + len];
            if p[0] >= pid::SERV {
                if res.is_none() && (p[0] == pid::RES || p[0] == pid::ERR) {
                    res = Some(p.to_vec());
                }
            } else {
                self.count.dtos += 1;
                if p[0] == 0 {
                    self.count.samples += 1;
                }
            }
            i += 4 + len;
        }
        Ok(res)
    }

    /// Configures and starts one DAQ list on `event` with a timestamp,
    /// sampling `entries` (address, bytes; at most 255 each), packed into
    /// as few ODTs as MAX_DTO allows.
    pub fn start_daq(&mut self, event: u16, entries: &[(u32, u8)]) -> Result<(), MasterError> {
        let room = self.max_dto as usize;
        let mut odts: Vec<Vec<(u32, u8)>> = vec![Vec::new()];
        let mut used = 1 + 4;
        for &(addr, size) in entries {
            if used + size as usize > room {
                odts.push(Vec::new());
                used = 1;
            }
            odts.last_mut().expect("an ODT").push((addr, size));
            used += size as usize;
        }
        self.request(&[cmd::FREE_DAQ])?;
        self.request(&[cmd::ALLOC_DAQ, 0, 1, 0])?;
        self.request(&[cmd::ALLOC_ODT, 0, 0, 0, odts.len() as u8])?;
        for (j, o) in odts.iter().enumerate() {
            self.request(&[cmd::ALLOC_ODT_ENTRY, 0, 0, 0, j as u8, o.len() as u8])?;
        }
        for (j, o) in odts.iter().enumerate() {
            self.request(&[cmd::SET_DAQ_PTR, 0, 0, 0, j as u8, 0])?;
            for &(addr, size) in o {
                let a = addr.to_le_bytes();
                self.request(&[cmd::WRITE_DAQ, 0xFF, size, 0, a[0], a[1], a[2], a[3]])?;
            }
        }
        let ev = event.to_le_bytes();
        self.request(&[cmd::SET_DAQ_LIST_MODE, 0x10, 0, 0, ev[0], ev[1], 1, 0])?;
        self.request(&[cmd::START_STOP_DAQ_LIST, 2, 0, 0])?;
        self.request(&[cmd::START_STOP_SYNCH, 1])?;
        Ok(())
    }

    /// Receives DTOs until `stop` says so (checked every 50 ms).
    pub fn receive_until(&mut self, stop: &dyn Fn() -> bool) -> Result<DaqCount, MasterError> {
        while !stop() {
            self.receive(Duration::from_millis(50))?;
        }
        Ok(self.count)
    }

    /// Stops DAQ and disconnects (a slave already gone is no error).
    pub fn close(mut self) -> DaqCount {
        let _ = self.request(&[cmd::START_STOP_SYNCH, 0]);
        let _ = self.request(&[cmd::DISCONNECT]);
        self.count
    }
}
