//! XCP on Ethernet over UDP: each XCP message is `LEN` (u16, the packet's
//! bytes), `CTR` (u16) and the packet; one datagram may carry several.
//!
//! The slave answers on a socket connected to its master from CONNECT on,
//! so the kernel delivers only that master's datagrams (one master at a
//! time: a second one gets no answer and times out) and reports a master
//! that went away (`ECONNREFUSED` on a send, from the ICMP port
//! unreachable): the session then ends as DISCONNECT would, and the port
//! listens for the next master. A connected master silent for
//! [`IDLE_TIMEOUT`] with no DAQ list running is let go too.
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crate::slave::{Memory, Slave};

/// Largest datagram the slave sends, bytes (an Ethernet frame's UDP
/// payload).
pub const MAX_DATAGRAM: usize = 1472;
/// A connected master silent this long, with no DAQ running, is dropped.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(30);

/// What the transport counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EthStats {
    /// Datagrams received from the master.
    pub datagrams_in: u64,
    /// Datagrams sent.
    pub datagrams_out: u64,
    /// Received messages whose length field did not fit the datagram.
    pub malformed: u64,
    /// Sessions ended because the master went away or fell silent.
    pub masters_lost: u64,
    /// DTO bytes that could not be sent (the socket's buffer full or the
    /// master gone).
    pub dto_bytes_dropped: u64,
}

/// The UDP side of one XCP slave.
pub struct UdpTransport {
    sock: UdpSocket,
    local: SocketAddr,
    master: Option<SocketAddr>,
    ctr: u16,
    out: Vec<u8>,
    last_command: Instant,
    stats: EthStats,
    master_gone: bool,
    res: Vec<u8>,
    rx: Vec<u8>,
}

impl UdpTransport {
    /// Binds `addr` (port 0: any free port; [`UdpTransport::local_addr`]
    /// says which).
    pub fn bind(addr: SocketAddr) -> io::Result<Self> {
        let sock = UdpSocket::bind(addr)?;
        sock.set_nonblocking(true)?;
        let local = sock.local_addr()?;
        Ok(Self {
            sock,
            local,
            master: None,
            ctr: 0,
            out: Vec::with_capacity(MAX_DATAGRAM),
            last_command: Instant::now(),
            stats: EthStats::default(),
            master_gone: false,
            res: Vec::with_capacity(256),
            rx: vec![0; 65536],
        })
    }

    /// The address the slave listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The connected master, if any.
    pub fn master(&self) -> Option<SocketAddr> {
        self.master
    }

    /// What the transport counted.
    pub fn stats(&self) -> EthStats {
        self.stats
    }

    /// Handles every command datagram waiting (never blocks): each
    /// command's response is sent at once, after the DTOs queued before
    /// it. Returns the commands handled.
    pub fn poll(&mut self, slave: &mut Slave, mem: &mut dyn Memory) -> io::Result<usize> {
        let mut handled = 0;
        if std::mem::take(&mut self.master_gone) {
            self.lose_master(slave)?;
        }
        loop {
            let (n, from) = match self.sock.recv_from(&mut self.rx) {
                Ok(x) => x,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                    self.lose_master(slave)?;
                    continue;
                }
                Err(e) => return Err(e),
            };
            if self.master.is_none() {
                // The first master: answer only it from now on.
                self.sock.connect(from)?;
                self.master = Some(from);
            }
            self.stats.datagrams_in += 1;
            self.last_command = Instant::now();
            let mut i = 0;
            while i + 4 <= n {
                let len = u16::from_le_bytes([self.rx[i], self.rx[i + 1]]) as usize;
                if len == 0 || i + 4 + len > n {
                    self.stats.malformed += 1;
                    break;
                }
                let mut res = std::mem::take(&mut self.res);
                slave.command(&self.rx[i + 4..i + 4 + len], mem, &mut res);
                handled += 1;
                if !res.is_empty() {
                    self.push(&res);
                    self.flush();
                }
                self.res = res;
                i += 4 + len;
            }
            if !slave.connected() {
                self.release()?;
            }
        }
        if self.master.is_some()
            && !slave.daq_running()
            && self.last_command.elapsed() > IDLE_TIMEOUT
        {
            self.lose_master(slave)?;
        }
        Ok(handled)
    }

    /// Queues one DTO (sent when the datagram is full or at
    /// [`UdpTransport::flush`]).
    pub fn send_dto(&mut self, dto: &[u8]) {
        if self.out.len() + 4 + dto.len() > MAX_DATAGRAM {
            self.flush();
        }
        self.push(dto);
    }

    fn push(&mut self, packet: &[u8]) {
        self.out
            .extend_from_slice(&(packet.len() as u16).to_le_bytes());
        self.out.extend_from_slice(&self.ctr.to_le_bytes());
        self.out.extend_from_slice(packet);
        self.ctr = self.ctr.wrapping_add(1);
    }

    /// Sends what is queued. A full socket buffer loses the datagram
    /// (counted); a master gone ends the session at the next
    /// [`UdpTransport::poll`].
    pub fn flush(&mut self) {
        if self.out.is_empty() {
            return;
        }
        let r = if self.master.is_some() && !self.master_gone {
            self.sock.send(&self.out)
        } else {
            Err(io::Error::from(io::ErrorKind::NotConnected))
        };
        match r {
            Ok(_) => self.stats.datagrams_out += 1,
            Err(e) => {
                self.stats.dto_bytes_dropped += self.out.len() as u64;
                if e.kind() == io::ErrorKind::ConnectionRefused {
                    self.master_gone = true;
                }
            }
        }
        self.out.clear();
    }

    fn lose_master(&mut self, slave: &mut Slave) -> io::Result<()> {
        if self.master.is_some() {
            self.stats.masters_lost += 1;
        }
        slave.drop_session();
        self.release()
    }

    /// Back to listening for any master: a fresh socket on the same port.
    fn release(&mut self) -> io::Result<()> {
        if self.master.take().is_none() {
            return Ok(());
        }
        self.out.clear();
        // An unconnected socket again (std cannot dissolve a connect):
        // close the old one first, then bind its port afresh.
        let placeholder = UdpSocket::bind(SocketAddr::new(self.local.ip(), 0))?;
        drop(std::mem::replace(&mut self.sock, placeholder));
        let fresh = UdpSocket::bind(self.local)?;
        fresh.set_nonblocking(true)?;
        self.sock = fresh;
        Ok(())
    }
}
