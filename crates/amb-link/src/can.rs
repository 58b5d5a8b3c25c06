//! SocketCAN link (classic CAN and CAN FD).
//!
//! One [`CanEnd`] per process and direction pair, bound to a CAN interface
//! (`vcan0`, `can0`, ...). Frames follow [`amb_signals::can`] (layout,
//! E2E protection, decoding rules) and `configs/can/amb.dbc`.
//!
//! ```no_run
//! use amb_link::{can, Endpoint};
//! use amb_signals::can::CanLayout;
//! let layout = CanLayout::preset(true); // CAN FD, default ids
//! let mut plant = can::open_plant("vcan0", &layout)?;
//! let mut ctrl = can::open_ctrl("vcan0", &layout)?;
//! # Ok::<(), amb_link::LinkError>(())
//! ```
//!
//! Socket set-up: a raw socket with CAN FD frames enabled (so that FD frames
//! on a classic layout, and classic frames on an FD layout, are seen and
//! counted as wrong kind), non-blocking, no kernel id filter (foreign ids
//! are counted in user space), `CAN_RAW_LOOPBACK` on (a peer on the same
//! host, e.g. on vcan, sees our frames) and `CAN_RAW_RECV_OWN_MSGS` off (we
//! never read our own frames back); both options are checked after setting.
//!
//! - `send` writes every frame of the message; a full transmit queue
//!   (`EAGAIN` / `ENOBUFS`) drops the rest of the message and counts it in
//!   [`LinkStats::overflow_dropped`]. If not even its first frame went out,
//!   the alive counter is rewound, so the receiver sees no gap.
//! - `try_recv` reads what is queued, frame by frame, until a message
//!   completes (at most [`MAX_FRAMES_PER_POLL`] frames per call); later
//!   frames stay in the socket for the next call. No allocation.
//! - `recv_until` sleeps in `ppoll()` until a frame arrives or the deadline
//!   passes (no spinning: the vcan guest is emulated and slow).
//! - A valid frame on one of the ids this end *sends* on can only come from
//!   another sender: a second rig with the same ids on the bus. At the
//!   [`SECOND_RIG_FRAMES`]th, `try_recv` fails with
//!   [`LinkError::SecondRig`] and the loops stop, rather than mix two rigs'
//!   data (claims refuse a second rig on one machine; this catches one on
//!   another machine sharing a physical bus).
use std::io;
use std::os::fd::AsRawFd;
use std::path::Path;
use std::time::Instant;

use amb_signals::can::{
    CanId, CanLayout, CanMessage, Decoder, DecoderStats, Encoder, WireFrame, MAX_FRAMES,
};
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, EmbeddedFrame, ExtendedId, Id, Socket,
    SocketOptions, StandardId,
};

use crate::faults::TxFaults;
use crate::{Endpoint, LinkError, LinkStats};
use amb_signals::can::{encode_status, Status, StatusRx};
use amb_signals::e2e::E2eTx;

/// Most frames one `try_recv` call reads before returning, so that a flood
/// of foreign traffic cannot keep it from returning.
pub const MAX_FRAMES_PER_POLL: usize = 1024;

/// Valid frames on this end's own transmit ids (message or status) after
/// which it stops with [`LinkError::SecondRig`]. This end never reads its
/// own frames back (`CAN_RAW_RECV_OWN_MSGS` off), so any such frame comes
/// from another sender; three, not one, so that a random frame that
/// happens to pass the CRC-8 (one in 256 on our ids) is not taken for a
/// rig.
pub const SECOND_RIG_FRAMES: u64 = 3;

/// `ARPHRD_CAN` from `linux/if_arp.h`: the link type of CAN interfaces.
const ARPHRD_CAN: u32 = 280;

/// One end of a CAN link: sends `Tx`, receives `Rx`.
pub struct CanEnd<Tx: CanMessage, Rx: CanMessage> {
    sock: CanFdSocket,
    iface: String,
    layout: CanLayout,
    tx_ids: [Id; MAX_FRAMES],
    enc: Encoder<Tx>,
    dec: Decoder<Rx>,
    sent: u64,
    received: u64,
    overflow_dropped: u64,
    faults: TxFaults,
    status_tx: E2eTx,
    status_rx: StatusRx,
    /// Valid frames seen on our own transmit ids, and the last such id.
    own_id_frames: u64,
    own_id_seen: CanId,
}

crate::end_aliases!(CanEnd: CanPlantEnd, CanCtrlEnd);

/// Opens the plant end on `iface` (e.g. `"vcan0"`).
pub fn open_plant(iface: &str, layout: &CanLayout) -> Result<CanPlantEnd, LinkError> {
    CanEnd::open(iface, layout)
}

/// Opens the controller end on `iface` (e.g. `"vcan0"`).
pub fn open_ctrl(iface: &str, layout: &CanLayout) -> Result<CanCtrlEnd, LinkError> {
    CanEnd::open(iface, layout)
}

fn to_socketcan_id(id: CanId) -> Option<Id> {
    Some(match id {
        CanId::Standard(v) => Id::Standard(StandardId::new(v)?),
        CanId::Extended(v) => Id::Extended(ExtendedId::new(v)?),
    })
}

fn from_socketcan_id(id: Id) -> CanId {
    match id {
        Id::Standard(v) => CanId::Standard(v.as_raw()),
        Id::Extended(v) => CanId::Extended(v.as_raw()),
    }
}

fn open_error(iface: &str, reason: String) -> LinkError {
    LinkError::Open {
        what: format!("CAN interface {iface}"),
        reason,
    }
}

/// True if this kernel can open CAN sockets at all.
fn kernel_has_socketcan() -> bool {
    // SAFETY: plain socket(2)/close(2) on an fd this function owns.
    unsafe {
        let fd = libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW);
        if fd < 0 {
            return io::Error::last_os_error().raw_os_error() != Some(libc::EAFNOSUPPORT);
        }
        libc::close(fd);
        true
    }
}

fn not_found(iface: &str) -> LinkError {
    let reason = if kernel_has_socketcan() {
        format!(
            "interface {iface} not found: create it with hil/vcan-up (or `ip link add dev {iface} \
             type vcan && ip link set {iface} mtu 72 && ip link set up {iface}`), or run inside \
             hil/vcan-guest"
        )
    } else {
        format!(
            "interface {iface} not found, and this kernel has no SocketCAN: run inside \
             hil/vcan-guest (an emulated guest with a real vcan0), or create {iface} with \
             hil/vcan-up on a kernel with CAN"
        )
    };
    open_error(iface, reason)
}

/// Checks what sysfs tells about `iface` before opening a socket on it, so
/// that the error can say what to do. Returns `Ok` if sysfs is not there.
fn precheck_interface(iface: &str, fd: bool) -> Result<(), LinkError> {
    let net = Path::new("/sys/class/net");
    if !net.is_dir() {
        return Ok(());
    }
    if iface.is_empty() || iface.contains('/') {
        return Err(open_error(iface, "not a valid interface name".into()));
    }
    let dir = net.join(iface);
    if !dir.exists() {
        return Err(not_found(iface));
    }
    let read_num = |name: &str| -> Option<u32> {
        let s = std::fs::read_to_string(dir.join(name)).ok()?;
        let s = s.trim();
        match s.strip_prefix("0x") {
            Some(hex) => u32::from_str_radix(hex, 16).ok(),
            None => s.parse().ok(),
        }
    };
    if let Some(t) = read_num("type") {
        if t != ARPHRD_CAN {
            return Err(open_error(
                iface,
                format!(
                    "{iface} is not a CAN interface (link type {t}); name a CAN or vcan interface"
                ),
            ));
        }
    }
    if let Some(flags) = read_num("flags") {
        if flags & libc::IFF_UP as u32 == 0 {
            return Err(open_error(
                iface,
                format!(
                    "{iface} is down: bring it up with `ip link set up {iface}` (hil/vcan-up does)"
                ),
            ));
        }
    }
    if fd {
        if let Some(mtu) = read_num("mtu") {
            if mtu as usize != libc::CANFD_MTU {
                return Err(open_error(
                    iface,
                    format!(
                        "{iface} has MTU {mtu}: it does not carry CAN FD frames; set \
                         `ip link set {iface} mtu 72` (vcan; on real hardware configure FD with \
                         `ip link set {iface} type can ... fd on`) or use a classic layout"
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn io_open_error(iface: &str, step: &str, e: io::Error) -> LinkError {
    match e.raw_os_error() {
        Some(libc::ENODEV) | Some(libc::ENXIO) => not_found(iface),
        Some(libc::EAFNOSUPPORT) => open_error(
            iface,
            "this kernel has no SocketCAN (address family AF_CAN not supported): run inside \
             hil/vcan-guest, or load the can, can-raw and vcan modules"
                .into(),
        ),
        Some(libc::EPERM) | Some(libc::EACCES) => open_error(
            iface,
            format!("{step}: permission denied ({e}); run as root or with CAP_NET_RAW"),
        ),
        _ => open_error(iface, format!("{step} failed: {e}")),
    }
}

impl<Tx: CanMessage, Rx: CanMessage> CanEnd<Tx, Rx> {
    /// Opens a raw CAN socket on `iface` for `layout` (classic or FD per
    /// `layout.fd`). Errors name the interface and say what to do.
    pub fn open(iface: &str, layout: &CanLayout) -> Result<Self, LinkError> {
        let layout_err = |e: amb_signals::can::LayoutError| LinkError::Open {
            what: format!("CAN link on {iface}"),
            reason: e.to_string(),
        };
        let enc = Encoder::<Tx>::new(layout).map_err(layout_err)?;
        let dec = Decoder::<Rx>::new(layout).map_err(layout_err)?;
        let mut tx_ids = [Id::Standard(StandardId::ZERO); MAX_FRAMES];
        for (k, slot) in tx_ids.iter_mut().enumerate().take(layout.frames(Tx::KIND)) {
            *slot =
                to_socketcan_id(layout.frame_id(Tx::KIND, k)).ok_or_else(|| LinkError::Open {
                    what: format!("CAN link on {iface}"),
                    reason: "frame id out of range".into(),
                })?;
        }

        precheck_interface(iface, layout.fd)?;
        let sock = CanFdSocket::open(iface)
            .map_err(|e| io_open_error(iface, "opening a raw CAN socket", e))?;
        let setup = |what: &str, r: io::Result<()>| r.map_err(|e| io_open_error(iface, what, e));
        setup("setting it non-blocking", sock.set_nonblocking(true))?;
        setup("enabling CAN_RAW_LOOPBACK", sock.set_loopback(true))?;
        setup(
            "disabling CAN_RAW_RECV_OWN_MSGS",
            sock.set_recv_own_msgs(false),
        )?;
        setup(
            "clearing the error-frame mask",
            sock.set_error_filter_drop_all(),
        )?;
        setup("accepting all ids", sock.set_filter_accept_all())?;
        let own = sock
            .recv_own_msgs()
            .map_err(|e| io_open_error(iface, "reading CAN_RAW_RECV_OWN_MSGS", e))?;
        let lo = sock
            .loopback()
            .map_err(|e| io_open_error(iface, "reading CAN_RAW_LOOPBACK", e))?;
        if own || !lo {
            return Err(open_error(
                iface,
                format!(
                    "the kernel kept CAN_RAW_RECV_OWN_MSGS={own} CAN_RAW_LOOPBACK={lo} (wanted \
                     false/true): this end would read its own frames or hide them from a local peer"
                ),
            ));
        }
        Ok(Self {
            sock,
            iface: iface.to_owned(),
            layout: *layout,
            tx_ids,
            enc,
            dec,
            sent: 0,
            received: 0,
            overflow_dropped: 0,
            faults: TxFaults::NONE,
            status_tx: E2eTx::new(layout.status_data_id(Tx::KIND)),
            status_rx: StatusRx::new(layout, Rx::KIND),
            own_id_frames: 0,
            own_id_seen: CanId::Extended(0),
        })
    }

    /// The interface this end is bound to.
    pub fn interface(&self) -> &str {
        &self.iface
    }

    /// The layout in use.
    pub fn layout(&self) -> &CanLayout {
        &self.layout
    }

    /// The decoder's own counters, including what [`LinkStats`] has no field
    /// for: accepted frames and discarded incomplete groups.
    pub fn decoder_stats(&self) -> DecoderStats {
        self.dec.stats()
    }

    /// Sets the tick the next received message's 16-bit tick is widened
    /// around (see [`amb_signals::can`]); needed only when joining a run
    /// after tick 32767.
    pub fn set_rx_tick_reference(&mut self, tick: u32) {
        self.dec.set_tick_reference(tick);
    }

    fn write(&self, k: usize, f: &WireFrame) -> io::Result<()> {
        let id = self.tx_ids[k];
        if f.fd {
            let mut frame = CanFdFrame::new(id, f.payload())
                .ok_or_else(|| io::Error::from(io::ErrorKind::InvalidInput))?;
            frame.set_brs(f.brs);
            self.sock.write_frame(&frame)
        } else {
            let frame = CanDataFrame::new(id, f.payload())
                .ok_or_else(|| io::Error::from(io::ErrorKind::InvalidInput))?;
            self.sock.write_frame(&frame)
        }
    }

    fn feed(&mut self, frame: &CanAnyFrame) -> Option<Rx> {
        let (id, data, fd): (CanId, &[u8], bool) = match frame {
            CanAnyFrame::Normal(f) => (from_socketcan_id(f.id()), f.data(), false),
            CanAnyFrame::Fd(f) => (from_socketcan_id(f.id()), f.data(), true),
            // A remote frame on one of our ids has the wrong kind; elsewhere
            // it is foreign.
            CanAnyFrame::Remote(f) => (from_socketcan_id(f.id()), &[], false),
            // Not subscribed (error mask 0); if one comes anyway, its id is
            // an error class, not ours.
            CanAnyFrame::Error(_) => (CanId::Extended(u32::MAX), &[], false),
        };
        // The peer's status frames are its own id, not one of the messages.
        let data_frame = matches!(frame, CanAnyFrame::Normal(_) | CanAnyFrame::Fd(_));
        if data_frame && fd == self.layout.fd && self.sends_on(id, data) {
            self.own_id_frames += 1;
            self.own_id_seen = id;
        }
        if data_frame && fd == self.layout.fd && self.status_rx.owns(id) {
            self.status_rx.feed(data);
            return None;
        }
        self.dec.feed(id, data, fd).message()
    }

    /// True if `data` on `id` is a valid frame (length and E2E CRC) of one
    /// of the ids this end sends on: then another sender uses our ids.
    fn sends_on(&self, id: CanId, data: &[u8]) -> bool {
        let l = &self.layout;
        let data_id = if let Some(k) = l.slot_of(Tx::KIND, id) {
            (data.len() == l.frame_len(Tx::KIND)).then(|| l.data_id(Tx::KIND, k))
        } else if id == l.status_id(Tx::KIND) {
            (data.len() == amb_signals::can::STATUS_LEN).then(|| l.status_data_id(Tx::KIND))
        } else {
            None
        };
        data_id.is_some_and(|d| data[0] == amb_signals::e2e::frame_crc(d, data))
    }

    /// [`LinkError::SecondRig`] once [`SECOND_RIG_FRAMES`] valid frames came
    /// on our own ids.
    fn check_second_rig(&self) -> Result<(), LinkError> {
        if self.own_id_frames < SECOND_RIG_FRAMES {
            return Ok(());
        }
        Err(LinkError::SecondRig {
            iface: self.iface.clone(),
            id: format!("{:#05x}", self.own_id_seen.raw()),
            frames: self.own_id_frames,
            role: match Tx::KIND {
                amb_signals::can::MessageKind::Sensor => "plant",
                amb_signals::can::MessageKind::Command => "controller",
            },
        })
    }

    /// Waits until the socket is readable or `deadline` passes.
    fn wait_readable(&self, deadline: Instant) -> Result<(), LinkError> {
        let left = deadline.saturating_duration_since(Instant::now());
        let ts = libc::timespec {
            tv_sec: left.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: left.subsec_nanos() as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd: self.sock.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd and a valid timespec, both on the stack.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if r < 0 {
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(LinkError::Recv(format!(
                    "poll on CAN interface {} failed: {e}",
                    self.iface
                )));
            }
        }
        Ok(())
    }
}

fn is_overflow(e: &io::Error) -> bool {
    e.kind() == io::ErrorKind::WouldBlock || e.raw_os_error() == Some(libc::ENOBUFS)
}

impl<Tx: CanMessage, Rx: CanMessage> Endpoint for CanEnd<Tx, Rx> {
    type Tx = Tx;
    type Rx = Rx;

    fn send(&mut self, msg: &Tx) -> Result<(), LinkError> {
        // What comes back answers what this end sends (a command answers a
        // sample a tick or two old): widen received 16-bit ticks around
        // the tick sent last, so a peer that joins at any tick (a
        // restarted controller after tick 32767) is decoded right.
        self.dec.set_tick_reference(msg.tick());
        let counter = self.enc.counter();
        let mut group = self.enc.encode(msg);
        for (k, f) in group.as_mut_slice().iter_mut().enumerate() {
            let len = f.payload().len();
            if !self.faults.pass(&mut f.data[..len]) {
                continue;
            }
            let f = &*f;
            let mut r = self.write(k, f);
            if matches!(&r, Err(e) if e.kind() == io::ErrorKind::Interrupted) {
                r = self.write(k, f);
            }
            match r {
                Ok(()) => {}
                Err(e) if is_overflow(&e) => {
                    self.overflow_dropped += 1;
                    if k == 0 {
                        self.enc.set_counter(counter);
                    }
                    return Ok(());
                }
                Err(e) => {
                    let hint = match e.raw_os_error() {
                        Some(libc::ENETDOWN) => {
                            format!("; the interface is down: `ip link set up {}`", self.iface)
                        }
                        Some(libc::EINVAL) if f.fd => format!(
                            "; is {} CAN FD capable (`ip link set {} mtu 72` for vcan)?",
                            self.iface, self.iface
                        ),
                        _ => String::new(),
                    };
                    return Err(LinkError::Send(format!(
                        "writing {} frame {k} to CAN interface {}: {e}{hint}",
                        Tx::KIND.name(),
                        self.iface
                    )));
                }
            }
        }
        self.sent += 1;
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<Rx>, LinkError> {
        for _ in 0..MAX_FRAMES_PER_POLL {
            match self.sock.read_frame() {
                Ok(frame) => {
                    let m = self.feed(&frame);
                    self.check_second_rig()?;
                    if let Some(m) = m {
                        self.received += 1;
                        return Ok(Some(m));
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                // A read of neither CAN_MTU nor CANFD_MTU bytes: not a frame
                // of ours; count it with the foreign traffic.
                Err(e) if e.kind() == io::ErrorKind::InvalidData => {
                    self.dec.feed(CanId::Extended(u32::MAX), &[], false);
                }
                Err(e) => {
                    let hint = if e.raw_os_error() == Some(libc::ENETDOWN) {
                        format!("; the interface went down: `ip link set up {}`", self.iface)
                    } else {
                        String::new()
                    };
                    return Err(LinkError::Recv(format!(
                        "reading CAN interface {}: {e}{hint}",
                        self.iface
                    )));
                }
            }
        }
        Ok(None)
    }

    fn recv_until(&mut self, deadline: Instant) -> Result<Option<Rx>, LinkError> {
        loop {
            if let Some(m) = self.try_recv()? {
                return Ok(Some(m));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            self.wait_readable(deadline)?;
        }
    }

    fn stats(&self) -> LinkStats {
        LinkStats::framed(
            self.sent,
            self.received,
            &self.dec.stats(),
            self.overflow_dropped,
            &self.faults,
        )
    }

    fn set_tx_faults(&mut self, f: TxFaults) -> Result<(), LinkError> {
        self.faults = f;
        Ok(())
    }

    fn send_status(&mut self, status: &Status) -> Result<bool, LinkError> {
        let f = encode_status(&self.layout, Tx::KIND, &mut self.status_tx, status);
        let id = to_socketcan_id(f.id)
            .ok_or_else(|| LinkError::Send(format!("status id {} out of range", f.id)))?;
        let r = if f.fd {
            match CanFdFrame::new(id, f.payload()) {
                Some(mut frame) => {
                    frame.set_brs(f.brs);
                    self.sock.write_frame(&frame)
                }
                None => Err(io::Error::from(io::ErrorKind::InvalidInput)),
            }
        } else {
            match CanDataFrame::new(id, f.payload()) {
                Some(frame) => self.sock.write_frame(&frame),
                None => Err(io::Error::from(io::ErrorKind::InvalidInput)),
            }
        };
        match r {
            Ok(()) => Ok(true),
            // A full queue loses a status frame, never a message: the next
            // one comes in a few periods.
            Err(e) if is_overflow(&e) => Ok(false),
            Err(e) => Err(LinkError::Send(format!(
                "writing the status frame to CAN interface {}: {e}",
                self.iface
            ))),
        }
    }

    fn peer_status(&self) -> Option<crate::PeerStatus> {
        Some(crate::PeerStatus {
            last: self.status_rx.last,
            received: self.status_rx.received,
            rejected: self.status_rx.rejected,
        })
    }

    fn name(&self) -> &'static str {
        if self.layout.fd {
            "canfd"
        } else {
            "can"
        }
    }
}

/// Whether `iface` exists, is a CAN interface, is up and (for `fd`) has the
/// CAN FD MTU; `Err` says what is missing. For tests and `amb` preflight
/// checks.
pub fn check_interface(iface: &str, fd: bool) -> Result<(), LinkError> {
    if !Path::new("/sys/class/net").is_dir() {
        return Err(open_error(iface, "no /sys/class/net to inspect".into()));
    }
    precheck_interface(iface, fd)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use std::time::Duration;

    use amb_signals::can::{CanLayout, Encoder, MessageKind};
    use amb_signals::e2e::next_counter;
    use amb_signals::{command_flags, sample_flags, AXES, COILS};
    use amb_signals::{CurrentCommand, SensorSample};

    /// Counts heap allocations per thread, to check that `send`, `try_recv`
    /// and `recv_until` allocate nothing.
    #[global_allocator]
    static GLOBAL: amb_testkit::CountingAlloc = amb_testkit::CountingAlloc;

    /// vcan tests share one bus: run them one at a time.
    static BUS: Mutex<()> = Mutex::new(());

    fn iface() -> String {
        std::env::var("AMB_CAN_IFACE").unwrap_or_else(|_| "vcan0".into())
    }

    /// The interface for a vcan test, or `None` (with a notice) to skip.
    fn vcan(fd: bool) -> Option<String> {
        let i = iface();
        match check_interface(&i, fd) {
            Ok(()) => Some(i),
            Err(e) => {
                eprintln!(
                    "SKIPPED (needs {i}{}: run inside hil/vcan-guest): {e}",
                    if fd { " with MTU 72" } else { "" }
                );
                None
            }
        }
    }

    fn lock() -> std::sync::MutexGuard<'static, ()> {
        BUS.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn soon() -> Instant {
        Instant::now() + Duration::from_secs(5)
    }

    fn xorshift(s: &mut u32) -> u32 {
        *s ^= *s << 13;
        *s ^= *s >> 17;
        *s ^= *s << 5;
        *s
    }

    fn sample(s: &mut u32, tick: u32) -> SensorSample {
        let mut adc_counts = [0i16; AXES];
        adc_counts.iter_mut().for_each(|c| *c = xorshift(s) as i16);
        let flags = if tick % 7 == 3 {
            sample_flags::FAULT
        } else {
            0
        };
        SensorSample {
            tick,
            flags,
            adc_counts,
        }
    }

    fn command(s: &mut u32, tick: u32) -> CurrentCommand {
        let mut coil_counts = [0u16; COILS];
        coil_counts.iter_mut().for_each(|c| *c = xorshift(s) as u16);
        CurrentCommand {
            answers_tick: tick,
            flags: command_flags::ENABLE,
            coil_counts,
        }
    }

    /// Drains what is queued (e.g. stray frames of an earlier test).
    fn drain<E: Endpoint>(e: &mut E) {
        while e
            .recv_until(Instant::now() + Duration::from_millis(20))
            .unwrap()
            .is_some()
        {}
    }

    #[test]
    fn open_errors_name_the_interface_and_say_what_to_do() {
        // (The allocation counter used by the vcan tests does count.)
        amb_testkit::assert_counter_counts();

        let e = open_plant("ambnosuch0", &CanLayout::CLASSIC)
            .err()
            .expect("no such interface");
        let msg = e.to_string();
        assert!(msg.contains("ambnosuch0"), "{msg}");
        assert!(msg.contains("hil/vcan-guest"), "{msg}");
        let bad = CanLayout {
            max_delta_counter: 0,
            ..CanLayout::CLASSIC
        };
        let msg = open_ctrl("vcan0", &bad)
            .err()
            .expect("bad layout")
            .to_string();
        assert!(
            msg.contains("vcan0") && msg.contains("max_delta_counter"),
            "{msg}"
        );
        if Path::new("/sys/class/net/lo").exists() {
            let msg = open_plant("lo", &CanLayout::CLASSIC)
                .err()
                .expect("lo")
                .to_string();
            assert!(msg.contains("not a CAN interface"), "{msg}");
        }
        eprintln!("example: {e}");
    }

    /// Lockstep exchange over a real vcan: handshake, then `n` samples and
    /// their answers, all unchanged, nothing rejected, no own frames read.
    fn exchange(fd: bool) {
        let Some(i) = vcan(fd) else { return };
        let _bus = lock();
        let layout = CanLayout::preset(fd);
        let mut plant = open_plant(&i, &layout).unwrap();
        let mut ctrl = open_ctrl(&i, &layout).unwrap();
        assert_eq!(plant.name(), if fd { "canfd" } else { "can" });
        drain(&mut plant);
        drain(&mut ctrl);

        let ready = CurrentCommand::ready();
        ctrl.send(&ready).unwrap();
        assert_eq!(plant.recv_until(soon()).unwrap(), Some(ready));
        let mut s = 0x5EED_0001;
        let n = 300u32;
        let mut ok = true;
        let ((), allocated) = amb_testkit::count_allocations(|| {
            for k in 0..n {
                let smp = sample(&mut s, k);
                plant.send(&smp).unwrap();
                ok &= ctrl.recv_until(soon()).unwrap() == Some(smp);
                let cmd = command(&mut s, k);
                ctrl.send(&cmd).unwrap();
                // Half the answers through try_recv, spinning, half sleeping.
                let got = if k % 2 == 0 {
                    plant.recv_until(soon()).unwrap()
                } else {
                    let end = soon();
                    loop {
                        if let Some(m) = plant.try_recv().unwrap() {
                            break Some(m);
                        }
                        if Instant::now() > end {
                            break None;
                        }
                    }
                };
                ok &= got == Some(cmd);
            }
        });
        assert!(
            ok,
            "a message arrived changed or not at all: {:?} / {:?}",
            plant.stats(),
            ctrl.stats()
        );
        assert_eq!(allocated, 0, "send / try_recv / recv_until allocated");
        // Neither end reads its own frames back: they would show up as
        // foreign ids (own Tx ids are not own Rx ids).
        assert!(plant
            .recv_until(Instant::now() + Duration::from_millis(50))
            .unwrap()
            .is_none());
        assert!(ctrl
            .recv_until(Instant::now() + Duration::from_millis(50))
            .unwrap()
            .is_none());
        for (who, st, sent, received) in [
            ("plant", plant.stats(), n as u64, n as u64 + 1),
            ("ctrl", ctrl.stats(), n as u64 + 1, n as u64),
        ] {
            assert_eq!(st.sent, sent, "{who} sent");
            assert_eq!(st.received, received, "{who} received");
            assert_eq!(st.rejected(), 0, "{who}: {st:?}");
            assert_eq!(
                st.foreign_ignored, 0,
                "{who} read foreign (own?) frames: {st:?}"
            );
            assert_eq!(st.overflow_dropped, 0, "{who}");
        }
        assert_eq!(ctrl.decoder_stats().groups_discarded, 0);
    }

    /// A controller that joins after tick 32767 (restarted into a long
    /// run): the plant widens the 16-bit tick of its answers around the
    /// tick it sent last, so it reads them right whatever the gap since
    /// the last command it had.
    fn late_joiner(fd: bool) {
        let Some(i) = vcan(fd) else { return };
        let _bus = lock();
        let layout = CanLayout::preset(fd);
        let mut plant = open_plant(&i, &layout).unwrap();
        let mut s = 0x5EED_0002;
        {
            let mut first = open_ctrl(&i, &layout).unwrap();
            drain(&mut plant);
            drain(&mut first);
            for k in 0..3 {
                plant.send(&sample(&mut s, k)).unwrap();
                let got = first.recv_until(soon()).unwrap().unwrap();
                first.send(&command(&mut s, got.tick)).unwrap();
                assert_eq!(plant.recv_until(soon()).unwrap().unwrap().answers_tick, k);
            }
        }
        // The first controller is gone; 50,000 ticks later a new one joins.
        let mut late = open_ctrl(&i, &layout).unwrap();
        let mut answered = Vec::new();
        for k in 50_000..50_004u32 {
            plant.send(&sample(&mut s, k)).unwrap();
            if let Some(got) = late.recv_until(soon()).unwrap() {
                late.send(&command(&mut s, got.tick)).unwrap();
            }
            if let Some(c) = plant
                .recv_until(Instant::now() + Duration::from_millis(200))
                .unwrap()
            {
                answered.push(c.answers_tick);
            }
        }
        // The first answer may be lost to the counter's resynchronisation;
        // every one that is read is read as the tick it answers.
        assert!(answered.len() >= 2, "{answered:?}: {:?}", plant.stats());
        for (j, t) in answered.iter().enumerate() {
            assert!(
                (50_000..50_004).contains(t),
                "answer {j}: tick {t} ({answered:?})"
            );
        }
    }

    #[test]
    fn vcan_a_controller_joining_after_tick_32767_is_read_right_classic() {
        late_joiner(false);
    }

    #[test]
    fn vcan_a_controller_joining_after_tick_32767_is_read_right_fd() {
        late_joiner(true);
    }

    #[test]
    fn vcan_exchange_classic() {
        exchange(false);
    }

    #[test]
    fn vcan_exchange_fd() {
        exchange(true);
    }

    /// Two plants on one bus (two rigs with the same ids): each reads the
    /// other's samples on the ids it sends on, and stops at the third valid
    /// one with `SecondRig`, naming the bus and the id; corrupt frames on
    /// those ids (which pass no CRC) are not taken for a rig.
    fn second_rig(fd: bool) {
        let Some(i) = vcan(fd) else { return };
        let _bus = lock();
        let l = CanLayout::preset(fd);
        let [mut a, mut b] = [(); 2].map(|()| open_plant(&i, &l).unwrap());
        let mut s = 7u32;
        // One bit flipped in every frame: never valid.
        b.set_tx_faults(TxFaults::new(0.0, 1.0, 9).unwrap())
            .unwrap();
        for t in 0..20 {
            b.send(&sample(&mut s, t)).unwrap();
        }
        assert!(a
            .recv_until(Instant::now() + Duration::from_millis(50))
            .unwrap()
            .is_none());
        b.set_tx_faults(TxFaults::NONE).unwrap();
        let per_msg = l.frames(MessageKind::Sensor) as u32;
        for t in 0..SECOND_RIG_FRAMES as u32 / per_msg + 1 {
            b.send(&sample(&mut s, t)).unwrap();
        }
        match a.recv_until(soon()) {
            Err(LinkError::SecondRig {
                iface,
                frames,
                role,
                ..
            }) => {
                assert_eq!(
                    (iface.as_str(), frames, role),
                    (i.as_str(), SECOND_RIG_FRAMES, "plant")
                );
            }
            other => panic!("a plant read another plant's samples and ran on: {other:?}"),
        }
    }

    #[test]
    fn vcan_a_second_rig_with_our_ids_stops_the_end_classic() {
        second_rig(false);
    }

    #[test]
    fn vcan_a_second_rig_with_our_ids_stops_the_end_fd() {
        second_rig(true);
    }

    #[test]
    fn vcan_recv_until_sleeps_to_the_deadline() {
        let Some(i) = vcan(false) else { return };
        let _bus = lock();
        let mut ctrl = open_ctrl(&i, &CanLayout::CLASSIC).unwrap();
        drain(&mut ctrl);
        let t0 = Instant::now();
        let deadline = t0 + Duration::from_millis(30);
        assert!(ctrl.recv_until(deadline).unwrap().is_none());
        assert!(Instant::now() >= deadline);
    }

    /// Waits until `done(stats)` holds, reading (and expecting nothing) meanwhile.
    fn settle<E: Endpoint>(e: &mut E, what: &str, done: impl Fn(&LinkStats) -> bool) {
        let end = soon();
        while !done(&e.stats()) {
            let got = e
                .recv_until(Instant::now() + Duration::from_millis(10))
                .unwrap();
            assert!(
                got.is_none(),
                "{what}: an injected frame produced a message"
            );
            assert!(
                Instant::now() < end,
                "{what}: not counted in time: {:?}",
                e.stats()
            );
        }
    }

    /// The valid traffic of an injection test: messages and the counter
    /// the sender will use next.
    struct Traffic<M> {
        seed: u32,
        tick: u32,
        counter: u8,
        gen: fn(&mut u32, u32) -> M,
    }

    impl<M: CanMessage + PartialEq + std::fmt::Debug> Traffic<M> {
        fn message(&mut self) -> M {
            let m = (self.gen)(&mut self.seed, self.tick);
            self.tick += 1;
            m
        }
        /// A message the sender sends; the receiver must get it unchanged.
        fn valid<X: CanMessage>(
            &mut self,
            tx: &mut CanEnd<M, X>,
            rx: &mut CanEnd<X, M>,
            after: &str,
        ) {
            let m = self.message();
            tx.send(&m).unwrap();
            self.counter = next_counter(self.counter);
            assert_eq!(
                rx.recv_until(soon()).unwrap(),
                Some(m),
                "valid message after {after}"
            );
        }
    }

    fn write_raw(raw: &CanFdSocket, f: &WireFrame) {
        let id = to_socketcan_id(f.id).unwrap();
        if f.fd {
            raw.write_frame(&CanFdFrame::new(id, f.payload()).unwrap())
                .unwrap();
        } else {
            raw.write_frame(&CanDataFrame::new(id, f.payload()).unwrap())
                .unwrap();
        }
    }

    /// A raw socket injects faulty frames of message `M` between valid
    /// messages from `tx` to `rx`; each is counted and valid traffic goes on.
    fn inject<M, X>(
        fd: bool,
        mut tx: CanEnd<M, X>,
        mut rx: CanEnd<X, M>,
        gen: fn(&mut u32, u32) -> M,
    ) where
        M: CanMessage + PartialEq + std::fmt::Debug,
        X: CanMessage,
    {
        let layout = *tx.layout();
        let raw = CanFdSocket::open(tx.interface()).unwrap();
        let frames = layout.frames(M::KIND) as u64;
        let id0 = tx.tx_ids[0];
        let crafter = Encoder::<M>::new(&layout).unwrap();
        let mut t = Traffic {
            seed: 0xFACE_0001,
            tick: 0,
            counter: 0,
            gen,
        };
        drain(&mut rx);
        t.valid(&mut tx, &mut rx, "start");
        let base = rx.stats();

        // 1. Wrong CRC: the next message's first frame, one bit flipped.
        let mut g = crafter.encode_with_counter(&gen(&mut 7, t.tick), t.counter);
        g.as_mut_slice()[0].data[3] ^= 0x04;
        write_raw(&raw, &g.as_slice()[0]);
        settle(&mut rx, "wrong CRC", |st| {
            st.rejected_crc == base.rejected_crc + 1
        });
        t.valid(&mut tx, &mut rx, "wrong CRC");

        // 2. Repeated counter: a replay with the last valid message's counter.
        let last = (t.counter + 14) % 15;
        let replay = crafter.encode_with_counter(&gen(&mut 8, t.tick - 1), last);
        replay.as_slice().iter().for_each(|f| write_raw(&raw, f));
        settle(&mut rx, "repeated", |st| {
            st.rejected_repeated == base.rejected_repeated + frames
        });
        t.valid(&mut tx, &mut rx, "repeated counter");

        // 3. Wrong DLC / kind: 7 bytes on a classic id; on FD a 12-byte FD
        //    frame and a classic 8-byte frame on the FD id.
        let g = crafter.encode_with_counter(&gen(&mut 9, t.tick), t.counter);
        let f0 = g.as_slice()[0];
        let wrong = if fd {
            raw.write_frame(&CanFdFrame::new(id0, &f0.payload()[..12]).unwrap())
                .unwrap();
            raw.write_frame(&CanDataFrame::new(id0, &f0.payload()[..8]).unwrap())
                .unwrap();
            2
        } else {
            raw.write_frame(&CanDataFrame::new(id0, &f0.payload()[..7]).unwrap())
                .unwrap();
            1
        };
        settle(&mut rx, "wrong DLC", |st| {
            st.rejected_length == base.rejected_length + wrong
        });
        t.valid(&mut tx, &mut rx, "wrong DLC");

        // 4. Foreign ids: an unrelated id and the receiver's own Tx id.
        let other = StandardId::new(0x7F0).unwrap();
        raw.write_frame(&CanDataFrame::new(other, &[1, 2, 3]).unwrap())
            .unwrap();
        let own_tx = to_socketcan_id(layout.frame_id(X::KIND, 0)).unwrap();
        raw.write_frame(&CanDataFrame::new(own_tx, &[0; 8]).unwrap())
            .unwrap();
        settle(&mut rx, "foreign", |st| {
            st.foreign_ignored == base.foreign_ignored + 2
        });
        t.valid(&mut tx, &mut rx, "foreign ids");

        // 5. Skipped counter: the sender loses one message (its counter jumps
        //    by 2): rejected, the receiver resynchronises on it, and the next
        //    message is accepted.
        t.counter = next_counter(t.counter);
        tx.enc.set_counter(t.counter);
        let m = t.message();
        tx.send(&m).unwrap();
        t.counter = next_counter(t.counter);
        settle(&mut rx, "skipped", |st| {
            st.rejected_sequence == base.rejected_sequence + frames
        });
        t.valid(&mut tx, &mut rx, "skipped counter");
        t.valid(&mut tx, &mut rx, "skipped counter, again");

        let st = rx.stats();
        assert_eq!(st.rejected_crc, base.rejected_crc + 1);
        assert_eq!(st.rejected_repeated, base.rejected_repeated + frames);
        assert_eq!(st.rejected_length, base.rejected_length + wrong);
        assert_eq!(st.rejected_sequence, base.rejected_sequence + frames);
        assert_eq!(st.foreign_ignored, base.foreign_ignored + 2);
        assert_eq!(st.received, 7);
        assert_eq!(rx.decoder_stats().groups_discarded, 0);
        // The sender's socket saw all injected frames too and never made a
        // message of them; the replay's `frames` frames are valid frames on
        // the ids it sends on, so from the third on it takes them for a
        // second rig.
        match tx.try_recv() {
            Ok(None) => assert!(frames < SECOND_RIG_FRAMES),
            Err(LinkError::SecondRig { frames: n, .. }) => {
                assert!(frames >= SECOND_RIG_FRAMES && n == SECOND_RIG_FRAMES)
            }
            Ok(Some(_)) => panic!("the sender made a message of injected frames"),
            Err(e) => panic!("the sender: {e}"),
        }
        assert_eq!(tx.stats().received, 0);
    }

    fn injection(fd: bool) {
        let Some(i) = vcan(fd) else { return };
        let _bus = lock();
        let layout = CanLayout::preset(fd);
        // Samples: plant -> ctrl.
        let plant = open_plant(&i, &layout).unwrap();
        let ctrl = open_ctrl(&i, &layout).unwrap();
        inject(fd, plant, ctrl, sample);
        // Commands: ctrl -> plant.
        let plant = open_plant(&i, &layout).unwrap();
        let ctrl = open_ctrl(&i, &layout).unwrap();
        inject(fd, ctrl, plant, command);
    }

    #[test]
    fn vcan_injected_faults_classic() {
        injection(false);
    }

    #[test]
    fn vcan_injected_faults_fd() {
        injection(true);
    }
}
