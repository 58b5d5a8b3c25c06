//! The controller's XCP slave ([`amb_xcp`]): what it measures and what it
//! calibrates, at which addresses, and the memory it serves.
//!
//! - **Measurements** (`0x0001_0000` on): one [`XcpRecord`] per sample the
//!   loop answers, left in a preallocated queue by the loop (a full queue
//!   loses the record, counted) and sampled by the DAQ lists in the live
//!   thread: event 0 `loop_tick` at every sample, event 1 `loop_tick_10`
//!   at every 10th tick. UPLOAD reads the newest record.
//! - **Characteristics** (the calibration segment, `0x0002_0000` on): every
//!   tunable parameter of the controller ([`amb_control::tunable`], the
//!   controller file's keys) as an f64, 8 bytes each, in the table's
//!   order. A DOWNLOAD must cover whole characteristics; each value is
//!   checked against its limits, then the whole set as the controller
//!   file is ([`amb_config::controller::check_tuned`]), and applied at a
//!   sample boundary by the same path as `amb tune` (a `param_change`
//!   event per key). Page 0 is the working page, page 1 the reference
//!   page: the set the process started with, read-only; COPY_CAL_PAGE 1
//!   to 0 puts it back.
use amb_control::tunable::{self, Param};
use amb_control::{Controller, ControllerParams};
use amb_signals::{AXES, AXIS_NAMES};
use amb_tap::CtrlCounters;
use amb_xcp::desc::{Characteristic, Description, Event, Measurement, Segment, Transport, XcpType};
use std::net::SocketAddr;

use amb_xcp::eth::EthStats;
use amb_xcp::{ErrCode, Slave, SlaveStats, UdpTransport};

use crate::ctrl_view::{key_of, state_code};

/// First address of the measurements.
pub const MEAS_BASE: u32 = 0x0001_0000;
/// First address of the calibration segment.
pub const CAL_BASE: u32 = 0x0002_0000;
/// The DAQ event at every sample the loop answers.
pub const EVENT_TICK: u16 = 0;
/// The DAQ event at every 10th tick.
pub const EVENT_TICK_10: u16 = 1;
/// Ticks between two `loop_tick_10` events.
pub const DECIMATION: u32 = 10;
/// The DAQ events: (name, channel, loop ticks per event).
pub const EVENTS: [(&str, u16, u32); 2] = [
    ("loop_tick", EVENT_TICK, 1),
    ("loop_tick_10", EVENT_TICK_10, DECIMATION),
];

/// The largest command and data packets, bytes (MAX_CTO, MAX_DTO) on
/// `transport`: UDP 255 and 1400 (a DTO stays in one Ethernet frame),
/// CAN FD 64, classic CAN 8.
pub fn packet_sizes(transport: &Transport) -> (u8, u16) {
    match transport {
        Transport::Udp { .. } => (255, 1400),
        Transport::Can {
            fd_data_baudrate: Some(_),
            ..
        } => (64, 64),
        Transport::Can { .. } => (8, 8),
    }
}

/// What the loop leaves for XCP at every sample it answers.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct XcpRecord {
    /// The sample's tick.
    pub tick: u32,
    /// The supervisor state ([`state_code`]).
    pub state: u32,
    /// When the sample arrived, µs of the monotonic clock (wrapping).
    pub rx_us: u32,
    /// Compute time of the step, ns.
    pub compute_ns: u32,
    /// The sensor ADC counts, order `x1..z`.
    pub sensor_counts: [i16; AXES],
    /// The measured displacement (counts times the scaling), m.
    pub sensor_m: [f64; AXES],
    /// The filtered measurement the PID law saw, m.
    pub filtered_m: [f64; AXES],
    /// Setpoints, m.
    pub setpoint_m: [f64; AXES],
    /// Proportional terms, A.
    pub p_a: [f64; AXES],
    /// Integral terms, A.
    pub i_a: [f64; AXES],
    /// Derivative terms, A.
    pub d_a: [f64; AXES],
    /// Control currents (after the limit), A.
    pub control_a: [f64; AXES],
    /// Bias currents, A.
    pub bias_a: [f64; AXES],
    /// The loop's counters.
    pub counters: CtrlCounters,
    /// Records lost to a full queue before this one.
    pub records_dropped: u64,
}

impl XcpRecord {
    /// The record of the sample `counts`/`tick` just answered by `ctrl`.
    /// No allocation.
    pub fn of(
        ctrl: &Controller,
        tick: u32,
        counts: &[i16; AXES],
        rx_ns: u64,
        compute_ns: u64,
        counters: CtrlCounters,
    ) -> Self {
        let scale = ctrl.params().scaling.sensor_m_per_count;
        let mut r = XcpRecord {
            tick,
            state: state_code(ctrl),
            rx_us: (rx_ns / 1000) as u32,
            compute_ns: compute_ns.min(u32::MAX as u64) as u32,
            sensor_counts: *counts,
            setpoint_m: ctrl.setpoint_m(),
            control_a: ctrl.control_current_a(),
            bias_a: ctrl.bias_current_a(),
            counters,
            ..Default::default()
        };
        #[allow(clippy::needless_range_loop)] // four arrays by one index
        for k in 0..AXES {
            let a = ctrl.axis(k);
            r.sensor_m[k] = counts[k] as f64 * scale;
            r.filtered_m[k] = a.measurement_m();
            r.p_a[k] = a.kp_a_per_m() * (a.setpoint_m() - a.measurement_m());
            r.i_a[k] = a.integral_a();
            r.d_a[k] = a.derivative_a();
        }
        r
    }
}

/// A value of a record's field.
#[derive(Clone, Copy, Debug)]
enum Val {
    U32(u32),
    I16(i16),
    U64(u64),
    F64(f64),
}

impl Val {
    fn ty(self) -> XcpType {
        match self {
            Val::U32(_) => XcpType::U32,
            Val::I16(_) => XcpType::I16,
            Val::U64(_) => XcpType::U64,
            Val::F64(_) => XcpType::F64,
        }
    }
}

/// A field's name: `prefix`, the axis name if per axis, `suffix`.
type Name = (&'static str, Option<usize>, &'static str);

/// Every field of `r` in address order with its name, unit and comment:
/// the one place the layout is written ([`encode`] and [`measurements`]
/// both walk it).
fn visit(r: &XcpRecord, f: &mut dyn FnMut(Name, &'static str, &'static str, Val)) {
    f(
        ("tick", None, ""),
        "",
        "the sample's tick",
        Val::U32(r.tick),
    );
    f(
        ("state", None, ""),
        "",
        "supervisor state: 0 idle, 1 levitate, 2 run, 3 land, 4 fault",
        Val::U32(r.state),
    );
    f(
        ("rx_us", None, ""),
        "us",
        "when the sample arrived (monotonic clock, wrapping)",
        Val::U32(r.rx_us),
    );
    f(
        ("compute_ns", None, ""),
        "ns",
        "compute time of the step",
        Val::U32(r.compute_ns),
    );
    for k in 0..AXES {
        f(
            ("sensor_", Some(k), "_counts"),
            "counts",
            "sensor ADC counts",
            Val::I16(r.sensor_counts[k]),
        );
    }
    let per_axis: [(&'static str, &'static str, &'static str, &[f64; AXES]); 8] = [
        ("sensor_", "_m", "measured displacement", &r.sensor_m),
        (
            "filtered_",
            "_m",
            "filtered measurement the PID law saw",
            &r.filtered_m,
        ),
        ("setpoint_", "_m", "position setpoint", &r.setpoint_m),
        ("p_", "_a", "proportional term", &r.p_a),
        ("i_", "_a", "integral term", &r.i_a),
        ("d_", "_a", "derivative term", &r.d_a),
        (
            "control_",
            "_a",
            "control current (after the limit)",
            &r.control_a,
        ),
        ("bias_", "_a", "bias current", &r.bias_a),
    ];
    for (pre, suf, comment, v) in per_axis.iter() {
        let unit = if suf.ends_with("_m") { "m" } else { "A" };
        for k in 0..AXES {
            f((pre, Some(k), suf), unit, comment, Val::F64(v[k]));
        }
    }
    for (name, v) in r.counters.named() {
        f((name, None, ""), "", "loop counter", Val::U64(v));
    }
    f(
        ("records_dropped", None, ""),
        "",
        "XCP records lost to a full queue",
        Val::U64(r.records_dropped),
    );
}

/// A field of the layout: name, unit, comment, type, offset.
type Field = (Name, &'static str, &'static str, XcpType, usize);

/// Offsets with natural alignment, in visit order, and the record's size.
fn layout() -> (Vec<Field>, usize) {
    let mut out = Vec::new();
    let mut at = 0usize;
    visit(&XcpRecord::default(), &mut |n, u, c, v| {
        let ty = v.ty();
        at = at.next_multiple_of(ty.size());
        out.push((n, u, c, ty, at));
        at += ty.size();
    });
    (out, at.next_multiple_of(8))
}

/// Bytes of an encoded record (424).
pub const RECORD_BYTES: usize = 4 * 4 + 16 + 8 * AXES * 8 + 9 * 8;

/// `r` as the bytes the measurements' addresses point into
/// (`MEAS_BASE + offset`). No allocation.
pub fn encode(r: &XcpRecord, out: &mut [u8; RECORD_BYTES]) {
    let mut at = 0usize;
    visit(r, &mut |_, _, _, v| {
        let size = v.ty().size();
        at = at.next_multiple_of(size);
        let b = &mut out[at..at + size];
        match v {
            Val::U32(x) => b.copy_from_slice(&x.to_le_bytes()),
            Val::I16(x) => b.copy_from_slice(&x.to_le_bytes()),
            Val::U64(x) => b.copy_from_slice(&x.to_le_bytes()),
            Val::F64(x) => b.copy_from_slice(&x.to_le_bytes()),
        }
        at += size;
    });
}

fn name_of(n: Name) -> String {
    match n.1 {
        Some(k) => format!("{}{}{}", n.0, AXIS_NAMES[k], n.2),
        None => format!("{}{}", n.0, n.2),
    }
}

/// The measurements, in address order.
pub fn measurements() -> Vec<Measurement> {
    let (fields, _) = layout();
    fields
        .into_iter()
        .map(|(n, unit, comment, ty, off)| {
            let (min, max) = match ty {
                XcpType::I16 => (i16::MIN as f64, i16::MAX as f64),
                XcpType::U32 => (0.0, u32::MAX as f64),
                XcpType::U64 => (0.0, 1.8e19),
                _ => (-1e12, 1e12),
            };
            Measurement {
                name: name_of(n),
                comment: comment.into(),
                unit: unit.into(),
                ty,
                address: MEAS_BASE + off as u32,
                min,
                max,
                event: EVENT_TICK,
            }
        })
        .collect()
}

/// The calibration segment: the tunable parameters of a set, 8 bytes each.
#[derive(Clone, Debug, PartialEq)]
pub struct CalMap {
    params: Vec<(Param, (f64, f64))>,
    /// Bytes written so far of each characteristic (mask, bytes).
    pending: Vec<(u8, [u8; 8])>,
}

impl CalMap {
    /// The map of `p`'s tunable parameters (those that apply to it).
    pub fn of(p: &ControllerParams) -> Self {
        let mut params = Vec::new();
        tunable::for_each(p, |q| {
            let range = q.static_range(p).unwrap_or((f64::MIN, f64::MAX));
            params.push((q, range));
        });
        let pending = vec![(0, [0; 8]); params.len()];
        Self { params, pending }
    }

    /// The segment.
    pub fn segment(&self) -> Segment {
        Segment {
            address: CAL_BASE,
            size: 8 * self.params.len() as u32,
        }
    }

    /// The characteristics, in address order.
    pub fn characteristics(&self) -> Vec<Characteristic> {
        self.params
            .iter()
            .enumerate()
            .map(|(i, (q, (min, max)))| Characteristic {
                name: key_of(q),
                comment: format!("controller file key {}", key_of(q)),
                unit: q.unit().into(),
                ty: XcpType::F64,
                address: CAL_BASE + 8 * i as u32,
                min: *min,
                max: *max,
            })
            .collect()
    }

    fn read(&self, p: &ControllerParams, addr: u32, out: &mut [u8]) -> Result<(), ErrCode> {
        let seg = self.segment();
        if !seg.holds(addr, out.len()) {
            return Err(ErrCode::AccessDenied);
        }
        for (j, b) in out.iter_mut().enumerate() {
            let off = (addr - CAL_BASE) as usize + j;
            let v = self.params[off / 8].0.get(p).unwrap_or(f64::NAN);
            *b = v.to_le_bytes()[off % 8];
        }
        Ok(())
    }

    /// The changes a write of `data` at `addr` asks for. A
    /// characteristic written in pieces (classic CAN carries at most 6
    /// bytes per DOWNLOAD) is staged until all its 8 bytes are in; then it
    /// is checked against its limits (a refusal discards it). Returns the
    /// completed characteristics' values, none if nothing completed.
    fn changes(&mut self, addr: u32, data: &[u8]) -> Result<Vec<(Param, f64)>, ErrCode> {
        if !self.segment().holds(addr, data.len()) {
            return Err(ErrCode::AccessDenied);
        }
        let off = (addr - CAL_BASE) as usize;
        for (j, &b) in data.iter().enumerate() {
            let (i, k) = ((off + j) / 8, (off + j) % 8);
            self.pending[i].1[k] = b;
            self.pending[i].0 |= 1 << k;
        }
        let (first, last) = (off / 8, (off + data.len() - 1) / 8);
        let mut v = Vec::new();
        let mut refused = false;
        for i in first..=last {
            if self.pending[i].0 != 0xFF {
                continue;
            }
            let x = f64::from_le_bytes(self.pending[i].1);
            self.pending[i] = (0, [0; 8]);
            let (q, (min, max)) = self.params[i];
            if x >= min && x <= max {
                v.push((q, x));
            } else {
                refused = true;
            }
        }
        if refused {
            return Err(ErrCode::OutOfRange);
        }
        Ok(v)
    }
}

/// The A2L module name and GET_ID identification of a rig's controller.
pub fn ident(rig_name: &str) -> String {
    let mut s: String = rig_name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert_str(0, "amb_");
    }
    format!("{s}_ctrl")
}

/// What the controller's slave offers for the set `p` at `period_s` on
/// `transport`.
pub fn description(
    p: &ControllerParams,
    rig_name: &str,
    period_s: f64,
    transport: Transport,
) -> Description {
    let map = CalMap::of(p);
    let (max_cto, max_dto) = packet_sizes(&transport);
    let period_ns = (period_s * 1e9).round() as u64;
    Description {
        module: ident(rig_name),
        comment: format!("the AMB controller of rig {rig_name}"),
        ident: ident(rig_name),
        measurements: measurements(),
        characteristics: map.characteristics(),
        events: EVENTS
            .iter()
            .map(|&(name, channel, every)| Event {
                name: name.into(),
                short_name: name.replace("loop_", "").replace('_', ""),
                channel,
                cycle_ns: period_ns * every as u64,
            })
            .collect(),
        cal_segment: map.segment(),
        transport,
        max_cto,
        max_dto,
    }
}

/// Who owns the parameter set the loop runs on (the tuning server):
/// what XCP reads and writes through.
pub trait Calibrator {
    /// The set the loop runs on.
    fn live(&self) -> &ControllerParams;
    /// The set the loop started with (the reference page).
    fn reference(&self) -> &ControllerParams;
    /// Checks and applies `changes` as `amb tune` does, all or nothing:
    /// `OutOfRange` when the controller file's checks refuse them,
    /// `Generic` when the loop did not take the set.
    fn apply(&mut self, changes: &[(Param, f64)]) -> Result<(), ErrCode>;
}

/// The memory the slave serves: the newest record, the live and reference
/// sets (through the tuning server, which applies writes).
pub(crate) struct CtrlMemory<'a> {
    pub(crate) record: &'a [u8; RECORD_BYTES],
    pub(crate) map: &'a mut CalMap,
    pub(crate) server: &'a mut dyn Calibrator,
}

/// The measurements' memory alone (what DAQ samples).
pub(crate) struct RecordMemory<'a>(pub(crate) &'a [u8; RECORD_BYTES]);

fn read_record(rec: &[u8; RECORD_BYTES], addr: u32, out: &mut [u8]) -> Result<(), ErrCode> {
    let off = addr.wrapping_sub(MEAS_BASE) as usize;
    let b = rec
        .get(off..off.saturating_add(out.len()))
        .filter(|_| addr >= MEAS_BASE)
        .ok_or(ErrCode::AccessDenied)?;
    out.copy_from_slice(b);
    Ok(())
}

impl amb_xcp::Memory for RecordMemory<'_> {
    fn read(&self, _page: u8, addr: u32, out: &mut [u8]) -> Result<(), ErrCode> {
        read_record(self.0, addr, out)
    }
    fn write(&mut self, _addr: u32, _data: &[u8]) -> Result<(), ErrCode> {
        Err(ErrCode::AccessDenied)
    }
    fn restore_reference(&mut self) -> Result<(), ErrCode> {
        Err(ErrCode::AccessDenied)
    }
}

impl amb_xcp::Memory for CtrlMemory<'_> {
    fn read(&self, page: u8, addr: u32, out: &mut [u8]) -> Result<(), ErrCode> {
        if addr >= CAL_BASE {
            let p = if page == 1 {
                self.server.reference()
            } else {
                self.server.live()
            };
            self.map.read(p, addr, out)
        } else {
            read_record(self.record, addr, out)
        }
    }

    fn write(&mut self, addr: u32, data: &[u8]) -> Result<(), ErrCode> {
        let changes = self.map.changes(addr, data)?;
        if changes.is_empty() {
            return Ok(());
        }
        self.server.apply(&changes)
    }

    fn restore_reference(&mut self) -> Result<(), ErrCode> {
        let (live, reference) = (*self.server.live(), *self.server.reference());
        let changes: Vec<(Param, f64)> = self
            .map
            .params
            .iter()
            .filter_map(|&(q, _)| {
                let r = q.get(&reference)?;
                (q.get(&live) != Some(r)).then_some((q, r))
            })
            .collect();
        if changes.is_empty() {
            return Ok(());
        }
        self.server.apply(&changes)
    }
}

/// What the controller's XCP slave did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct XcpReport {
    /// Where it listened: `udp:ADDR:PORT` or `can:IFACE`.
    pub endpoint: String,
    /// The protocol layer's counts.
    pub slave: SlaveStats,
    /// The UDP transport's counts (zero on CAN).
    pub eth: EthStats,
    /// The CAN transport's counts, on CAN.
    pub can: Option<amb_xcp::can::CanStats>,
    /// Records the loop left.
    pub records: u64,
    /// Records lost to a full queue (the live thread fell behind).
    pub records_dropped: u64,
}

/// The transport under a slave.
enum Link {
    Udp(UdpTransport),
    Can(amb_xcp::can::CanTransport),
}

impl Link {
    fn send_dto(&mut self, d: &[u8]) {
        match self {
            Link::Udp(t) => t.send_dto(d),
            Link::Can(t) => t.send_dto(d),
        }
    }

    fn flush(&mut self) {
        match self {
            Link::Udp(t) => t.flush(),
            Link::Can(t) => t.flush(),
        }
    }

    fn poll(&mut self, s: &mut Slave, m: &mut dyn amb_xcp::Memory) -> std::io::Result<usize> {
        match self {
            Link::Udp(t) => t.poll(s, m),
            Link::Can(t) => t.poll(s, m),
        }
    }
}

/// The controller's XCP slave: bound before the loop starts, served from
/// the live thread ([`crate::tuning::CtrlLive`]).
pub struct XcpSlave {
    slave: Slave,
    transport: Link,
    map: CalMap,
    record: Box<[u8; RECORD_BYTES]>,
    records: u64,
}

impl XcpSlave {
    /// Binds the slave of `desc` (its calibration map from `p`) on `addr`.
    pub fn bind(
        addr: SocketAddr,
        desc: &Description,
        p: &ControllerParams,
    ) -> std::io::Result<Self> {
        Ok(Self::on(Link::Udp(UdpTransport::bind(addr)?), desc, p))
    }

    /// The slave of `desc` on the CAN interface, ids and bit rates of its
    /// transport (an `InvalidInput` error if that is not CAN), sending
    /// `frames`.
    pub fn open_can(
        desc: &Description,
        frames: amb_xcp::can::CanFrames,
        p: &ControllerParams,
    ) -> std::io::Result<Self> {
        let Transport::Can {
            interface,
            cmd_id,
            resp_id,
            ..
        } = &desc.transport
        else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the description's transport is not CAN",
            ));
        };
        let t = amb_xcp::can::CanTransport::open(interface, *cmd_id, *resp_id, frames)?;
        Ok(Self::on(Link::Can(t), desc, p))
    }

    fn on(transport: Link, desc: &Description, p: &ControllerParams) -> Self {
        Self {
            slave: Slave::new(desc),
            transport,
            map: CalMap::of(p),
            record: Box::new([0; RECORD_BYTES]),
            records: 0,
        }
    }

    /// Where it listens: `udp:ADDR:PORT` or `can:IFACE`.
    pub fn endpoint(&self) -> String {
        match &self.transport {
            Link::Udp(t) => format!("udp:{}", t.local_addr()),
            Link::Can(t) => format!("can:{}", t.iface()),
        }
    }

    /// Samples the DAQ lists with every record the loop left (its tick's
    /// events), sends the DTOs, then answers the master's commands.
    pub(crate) fn service(
        &mut self,
        records: &crossbeam::queue::ArrayQueue<XcpRecord>,
        dropped: u64,
        server: &mut dyn Calibrator,
    ) -> std::io::Result<()> {
        // Without DAQ only the newest record is read (UPLOAD): encode that
        // one alone.
        let mut newest = None;
        while let Some(mut r) = records.pop() {
            self.records += 1;
            r.records_dropped = dropped;
            if !self.slave.daq_running() {
                newest = Some(r);
                continue;
            }
            newest = None;
            encode(&r, &mut self.record);
            let mem = RecordMemory(&self.record);
            let t = &mut self.transport;
            self.slave
                .sample(EVENT_TICK, r.rx_us, &mem, &mut |d| t.send_dto(d));
            if r.tick.is_multiple_of(DECIMATION) {
                self.slave
                    .sample(EVENT_TICK_10, r.rx_us, &mem, &mut |d| t.send_dto(d));
            }
        }
        if let Some(r) = newest {
            encode(&r, &mut self.record);
        }
        self.transport.flush();
        let mut mem = CtrlMemory {
            record: &self.record,
            map: &mut self.map,
            server,
        };
        self.transport.poll(&mut self.slave, &mut mem)?;
        Ok(())
    }

    /// What it did.
    pub fn report(&self, dropped: u64) -> XcpReport {
        XcpReport {
            endpoint: self.endpoint(),
            slave: self.slave.stats(),
            eth: match &self.transport {
                Link::Udp(t) => t.stats(),
                Link::Can(_) => EthStats::default(),
            },
            can: match &self.transport {
                Link::Can(t) => Some(t.stats()),
                Link::Udp(_) => None,
            },
            records: self.records,
            records_dropped: dropped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_is_aligned_and_fills_the_record() {
        let (fields, size) = layout();
        assert_eq!(size, RECORD_BYTES);
        for w in fields.windows(2) {
            assert!(w[1].4 >= w[0].4 + w[0].3.size(), "{:?} overlaps", w[1].0);
        }
        for f in &fields {
            assert_eq!(f.4 % f.3.size(), 0, "{:?} aligned", f.0);
        }
    }

    #[test]
    fn encoded_fields_read_back_at_their_addresses() {
        let r = XcpRecord {
            tick: 77,
            sensor_counts: [1, -2, 3, -4, 5],
            p_a: [0.5, -0.25, 1.0, 2.0, -3.0],
            counters: CtrlCounters {
                samples: 123_456,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut b = [0u8; RECORD_BYTES];
        encode(&r, &mut b);
        let m = measurements();
        let get = |name: &str| {
            let x = m.iter().find(|x| x.name == name).unwrap();
            let off = (x.address - MEAS_BASE) as usize;
            x.ty.decode(&b[off..off + x.ty.size()])
        };
        assert_eq!(get("tick"), 77.0);
        assert_eq!(get("sensor_y1_counts"), -2.0);
        assert_eq!(get("sensor_z_counts"), 5.0);
        assert_eq!(get("p_y1_a"), -0.25);
        assert_eq!(get("p_z_a"), -3.0);
        assert_eq!(get("samples"), 123_456.0);
    }
}
