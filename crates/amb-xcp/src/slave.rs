//! The XCP slave's protocol layer: one command packet in, one response
//! packet out ([`Slave::command`]); DAQ lists sampled at an event
//! ([`Slave::sample`]), each ODT one DTO.
//!
//! Memory is the owner's ([`Memory`]): the slave only moves bytes and
//! keeps the session (connection, MTA, DAQ configuration). It allocates
//! when a master configures DAQ, never when it samples. Byte order is
//! Intel (little-endian), address granularity one byte, the
//! identification field of a DTO is the absolute ODT number, and the
//! first ODT of a sample carries a 4-byte timestamp in µs when its list's
//! mode asks for it.
use crate::desc::{Description, Segment};
use crate::proto::{cmd, daq_mode, pid, resource, session, ts_unit, ErrCode};

/// The slave's memory, as the owner of the values serves it.
///
/// Pages: 0 is the working page (what the loop runs on, writable), 1 the
/// reference page (the values the process started with, read-only).
pub trait Memory {
    /// Reads `out.len()` bytes at `addr` of `page` (for addresses outside
    /// the calibration segment the page does not matter).
    fn read(&self, page: u8, addr: u32, out: &mut [u8]) -> Result<(), ErrCode>;
    /// Writes `data` at `addr` of the working page. A refusal changes
    /// nothing (`OutOfRange`: a value outside its limits;
    /// `AccessDenied`: outside the calibration segment or not a whole
    /// characteristic).
    fn write(&mut self, addr: u32, data: &[u8]) -> Result<(), ErrCode>;
    /// COPY_CAL_PAGE from the reference page to the working page: the
    /// loop goes back to the values it started with.
    fn restore_reference(&mut self) -> Result<(), ErrCode>;
}

/// Where GET_ID's answer is uploaded from (outside every segment).
pub const IDENT_ADDR: u32 = 0xFFFF_0000;
/// Where GET_DAQ_EVENT_INFO's name of event `n` is uploaded from:
/// `EVENT_NAME_ADDR + 256 n`.
pub const EVENT_NAME_ADDR: u32 = 0xFFFE_0000;
/// The highest absolute ODT number + 1 (PIDs 0xFC..0xFF are the slave's
/// responses and events).
pub const MAX_ODTS: usize = 0xFC;

#[derive(Clone, Copy, Debug, Default)]
struct Entry {
    addr: u32,
    size: u8,
}

#[derive(Clone, Debug, Default)]
struct DaqList {
    odts: Vec<Vec<Entry>>,
    mode: u8,
    event: u16,
    prescaler: u8,
    priority: u8,
    selected: bool,
    running: bool,
    first_pid: u8,
    count: u8,
}

/// Where the dynamic DAQ configuration is in its sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Alloc {
    Freed,
    Daq,
    Odt,
    Entry,
}

/// What the slave counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SlaveStats {
    /// Command packets handled.
    pub commands: u64,
    /// Of them answered with an error packet (SYNCH's included).
    pub errors: u64,
    /// DTOs built.
    pub dtos: u64,
    /// DAQ samples (one per running list per event, after prescaling).
    pub daq_samples: u64,
    /// Successful writes to the calibration segment.
    pub writes: u64,
    /// Writes refused (nothing changed).
    pub writes_refused: u64,
    /// ODT entries that could not be read when sampled (sent as zeros).
    pub read_failures: u64,
}

/// One XCP slave session.
#[derive(Clone, Debug)]
pub struct Slave {
    max_cto: u8,
    max_dto: u16,
    max_entry: u8,
    events: Vec<(String, u64)>,
    cal: Segment,
    ident: Vec<u8>,
    connected: bool,
    mta: u32,
    daq: Vec<DaqList>,
    alloc: Alloc,
    ptr: Option<(usize, usize, usize)>,
    xcp_page: u8,
    stats: SlaveStats,
    scratch: Vec<u8>,
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

/// The minimum lengths of each command packet, bytes.
fn min_len(c: u8) -> usize {
    match c {
        cmd::CONNECT | cmd::GET_ID | cmd::UPLOAD | cmd::START_STOP_SYNCH => 2,
        cmd::SET_MTA | cmd::SHORT_UPLOAD | cmd::WRITE_DAQ | cmd::SET_DAQ_LIST_MODE => 8,
        cmd::DOWNLOAD => 2,
        cmd::SHORT_DOWNLOAD => 8,
        cmd::SET_DAQ_PTR | cmd::ALLOC_ODT_ENTRY => 6,
        cmd::ALLOC_ODT => 5,
        cmd::ALLOC_DAQ
        | cmd::START_STOP_DAQ_LIST
        | cmd::GET_DAQ_LIST_MODE
        | cmd::GET_DAQ_EVENT_INFO => 4,
        cmd::SET_CAL_PAGE => 4,
        cmd::GET_CAL_PAGE => 3,
        cmd::GET_SEGMENT_INFO | cmd::GET_PAGE_INFO => 4,
        cmd::COPY_CAL_PAGE => 5,
        _ => 1,
    }
}

type Res = Result<(), ErrCode>;

impl Slave {
    /// A slave for `d` (not connected, no DAQ lists).
    pub fn new(d: &Description) -> Self {
        Self {
            max_cto: d.max_cto,
            max_dto: d.max_dto,
            max_entry: crate::a2l::max_odt_entry_size(d),
            events: d
                .events
                .iter()
                .map(|e| (e.name.clone(), e.cycle_ns))
                .collect(),
            cal: d.cal_segment,
            ident: d.ident.as_bytes().to_vec(),
            connected: false,
            mta: 0,
            daq: Vec::new(),
            alloc: Alloc::Freed,
            ptr: None,
            xcp_page: 0,
            stats: SlaveStats::default(),
            scratch: Vec::with_capacity(d.max_dto as usize),
        }
    }

    /// Whether a master is connected.
    pub fn connected(&self) -> bool {
        self.connected
    }

    /// Whether a DAQ list runs.
    pub fn daq_running(&self) -> bool {
        self.daq.iter().any(|l| l.running)
    }

    /// Whether a running DAQ list is bound to `event`.
    pub fn samples_event(&self, event: u16) -> bool {
        self.daq.iter().any(|l| l.running && l.event == event)
    }

    /// What the slave counted.
    pub fn stats(&self) -> SlaveStats {
        self.stats
    }

    /// Ends the session as DISCONNECT does (a master that vanished): DAQ
    /// stops and its configuration is freed.
    pub fn drop_session(&mut self) {
        self.connected = false;
        self.free_daq();
    }

    fn free_daq(&mut self) {
        self.daq.clear();
        self.alloc = Alloc::Freed;
        self.ptr = None;
    }

    /// Handles one command packet `cto`; the response packet (RES or ERR)
    /// goes into `res` (cleared first). Before CONNECT every command but
    /// CONNECT goes unanswered (`res` empty), as the standard says.
    pub fn command(&mut self, cto: &[u8], mem: &mut dyn Memory, res: &mut Vec<u8>) {
        res.clear();
        let Some(&c) = cto.first() else {
            return;
        };
        if !self.connected && c != cmd::CONNECT {
            return;
        }
        self.stats.commands += 1;
        let r = if cto.len() < min_len(c) {
            Err(ErrCode::CmdSyntax)
        } else {
            self.dispatch(c, cto, mem, res)
        };
        if let Err(e) = r {
            self.stats.errors += 1;
            res.clear();
            res.push(pid::ERR);
            res.push(e as u8);
        }
    }

    fn dispatch(&mut self, c: u8, p: &[u8], mem: &mut dyn Memory, res: &mut Vec<u8>) -> Res {
        res.push(pid::RES);
        match c {
            cmd::CONNECT => {
                self.connected = true;
                let [lo, hi] = self.max_dto.to_le_bytes();
                // COMM_MODE_BASIC: Intel byte order, byte granularity,
                // GET_COMM_MODE_INFO available (bit 7).
                res.extend_from_slice(&[
                    resource::CAL_PAG | resource::DAQ,
                    0x80,
                    self.max_cto,
                    lo,
                    hi,
                    0x01,
                    0x01,
                ]);
            }
            cmd::DISCONNECT => self.drop_session(),
            cmd::GET_STATUS => {
                let st = if self.daq_running() {
                    session::DAQ_RUNNING
                } else {
                    0
                };
                res.extend_from_slice(&[st, 0, 0, 0, 0]);
            }
            cmd::SYNCH => return Err(ErrCode::CmdSynch),
            cmd::GET_COMM_MODE_INFO => {
                // No block modes, no interleaving; driver version 1.0.
                res.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0x10]);
            }
            cmd::GET_ID => {
                // Type 1 (the A2L's name, uploaded from the MTA); other
                // types: length 0.
                let len = if p[1] == 1 {
                    self.ident.len() as u32
                } else {
                    0
                };
                self.mta = IDENT_ADDR;
                res.extend_from_slice(&[0, 0, 0]);
                res.extend_from_slice(&len.to_le_bytes());
            }
            cmd::SET_MTA => self.mta = u32_at(p, 4),
            cmd::UPLOAD => {
                let n = p[1] as usize;
                if n == 0 || n > self.max_cto as usize - 1 {
                    return Err(ErrCode::OutOfRange);
                }
                let addr = self.mta;
                self.read(mem, addr, n, res)?;
                self.mta = addr.wrapping_add(n as u32);
            }
            cmd::SHORT_UPLOAD => {
                let n = p[1] as usize;
                if n == 0 || n > self.max_cto as usize - 1 {
                    return Err(ErrCode::OutOfRange);
                }
                let addr = u32_at(p, 4);
                self.read(mem, addr, n, res)?;
                self.mta = addr.wrapping_add(n as u32);
            }
            cmd::DOWNLOAD => {
                let n = p[1] as usize;
                if n == 0 || n > self.max_cto as usize - 2 || p.len() < 2 + n {
                    return Err(ErrCode::OutOfRange);
                }
                let addr = self.mta;
                self.write(mem, addr, &p[2..2 + n])?;
                self.mta = addr.wrapping_add(n as u32);
            }
            cmd::SHORT_DOWNLOAD => {
                let n = p[1] as usize;
                if n == 0 || n > self.max_cto as usize - 8 || p.len() < 8 + n {
                    return Err(ErrCode::OutOfRange);
                }
                let addr = u32_at(p, 4);
                self.write(mem, addr, &p[8..8 + n])?;
                self.mta = addr.wrapping_add(n as u32);
            }
            cmd::GET_CAL_PAGE => {
                // mode 0x01 ECU access, 0x02 XCP access; segment 0.
                if p[2] != 0 {
                    return Err(ErrCode::SegmentNotValid);
                }
                let page = if p[1] & 0x02 != 0 { self.xcp_page } else { 0 };
                res.extend_from_slice(&[0, 0, page]);
            }
            cmd::SET_CAL_PAGE => {
                let (mode, seg, page) = (p[1], p[2], p[3]);
                if seg != 0 && mode & 0x80 == 0 {
                    return Err(ErrCode::SegmentNotValid);
                }
                if page > 1 {
                    return Err(ErrCode::PageNotValid);
                }
                // The loop always runs on the working page.
                if mode & 0x01 != 0 && page != 0 {
                    return Err(ErrCode::ModeNotValid);
                }
                if mode & 0x02 != 0 {
                    self.xcp_page = page;
                }
            }
            cmd::COPY_CAL_PAGE => {
                // Reference (page 1) to working (page 0) of segment 0 only.
                if p[1] != 0 || p[3] != 0 {
                    return Err(ErrCode::SegmentNotValid);
                }
                if p[2] != 1 || p[4] != 0 {
                    return Err(ErrCode::PageNotValid);
                }
                self.write_result(mem.restore_reference())?;
            }
            cmd::GET_SEGMENT_INFO => {
                // mode 0: basic info (0 address, 1 length); 1: standard
                // info (2 pages, extension 0, no mapping, no compression
                // or encryption). Mapping info (mode 2): none.
                let (mode, seg, info) = (p[1], p[2], p[3]);
                if seg != 0 {
                    return Err(ErrCode::SegmentNotValid);
                }
                match (mode, info) {
                    (0, 0) => {
                        res.extend_from_slice(&[0, 0, 0]);
                        res.extend_from_slice(&self.cal.address.to_le_bytes());
                    }
                    (0, 1) => {
                        res.extend_from_slice(&[0, 0, 0]);
                        res.extend_from_slice(&self.cal.size.to_le_bytes());
                    }
                    (1, _) => res.extend_from_slice(&[2, 0, 0, 0, 0]),
                    _ => return Err(ErrCode::OutOfRange),
                }
            }
            cmd::GET_PAGE_INFO => {
                // Page 0: the ECU runs on it, XCP reads and writes it;
                // page 1: XCP reads it only. Init segment 0.
                if p[2] != 0 {
                    return Err(ErrCode::SegmentNotValid);
                }
                let props = match p[3] {
                    0 => 0x02 | 0x08 | 0x20,
                    1 => 0x04,
                    _ => return Err(ErrCode::PageNotValid),
                };
                res.extend_from_slice(&[props, 0]);
            }
            cmd::GET_PAG_PROCESSOR_INFO => {
                // One segment, no freeze.
                res.extend_from_slice(&[1, 0]);
            }
            cmd::GET_DAQ_PROCESSOR_INFO => {
                // Dynamic, prescaler, timestamps; identification field:
                // absolute ODT number; address extension free.
                let props = 0x01 | 0x02 | 0x10;
                let max_daq = crate::a2l::MAX_DAQ.to_le_bytes();
                let events = (self.events.len() as u16).to_le_bytes();
                res.extend_from_slice(&[
                    props, max_daq[0], max_daq[1], events[0], events[1], 0, 0x00,
                ]);
            }
            cmd::GET_DAQ_RESOLUTION_INFO => {
                // Granularity 1 byte; timestamp: 4 bytes, fixed, 1 µs, 1 tick.
                let ts_mode = 0x04 | 0x08 | (ts_unit::UNIT_1US << 4);
                res.extend_from_slice(&[1, self.max_entry, 1, 0, ts_mode, 1, 0]);
            }
            cmd::GET_DAQ_EVENT_INFO => {
                let ch = u16_at(p, 2) as usize;
                let Some((name, cycle_ns)) = self.events.get(ch) else {
                    return Err(ErrCode::OutOfRange);
                };
                let (cycle, unit) = crate::a2l::time_cycle(*cycle_ns);
                self.mta = EVENT_NAME_ADDR + 256 * ch as u32;
                res.extend_from_slice(&[0x04, 0xFF, name.len().min(255) as u8, cycle, unit, 0]);
            }
            cmd::GET_DAQ_CLOCK => {
                res.extend_from_slice(&[0, 0, 0]);
                res.extend_from_slice(&clock_us().to_le_bytes());
            }
            cmd::FREE_DAQ => self.free_daq(),
            cmd::ALLOC_DAQ => {
                if self.alloc != Alloc::Freed {
                    return Err(ErrCode::Sequence);
                }
                let n = u16_at(p, 2) as usize;
                if n > crate::a2l::MAX_DAQ as usize {
                    return Err(ErrCode::MemoryOverflow);
                }
                self.daq = vec![DaqList::default(); n];
                self.alloc = Alloc::Daq;
            }
            cmd::ALLOC_ODT => {
                if !matches!(self.alloc, Alloc::Daq | Alloc::Odt) {
                    return Err(ErrCode::Sequence);
                }
                let l = u16_at(p, 2) as usize;
                let n = p[4] as usize;
                let total: usize = self.daq.iter().map(|d| d.odts.len()).sum();
                let list = self.daq.get_mut(l).ok_or(ErrCode::OutOfRange)?;
                if total - list.odts.len() + n > MAX_ODTS {
                    return Err(ErrCode::MemoryOverflow);
                }
                list.odts = vec![Vec::new(); n];
                self.alloc = Alloc::Odt;
                self.number_pids();
            }
            cmd::ALLOC_ODT_ENTRY => {
                if !matches!(self.alloc, Alloc::Odt | Alloc::Entry) {
                    return Err(ErrCode::Sequence);
                }
                let (l, o, n) = (u16_at(p, 2) as usize, p[4] as usize, p[5] as usize);
                let odt = self
                    .daq
                    .get_mut(l)
                    .and_then(|d| d.odts.get_mut(o))
                    .ok_or(ErrCode::OutOfRange)?;
                *odt = vec![Entry::default(); n];
                self.alloc = Alloc::Entry;
            }
            cmd::SET_DAQ_PTR => {
                let (l, o, e) = (u16_at(p, 2) as usize, p[4] as usize, p[5] as usize);
                let list = self.daq.get(l).ok_or(ErrCode::OutOfRange)?;
                if list.running {
                    return Err(ErrCode::DaqActive);
                }
                let odt = list.odts.get(o).ok_or(ErrCode::OutOfRange)?;
                if e >= odt.len() {
                    return Err(ErrCode::OutOfRange);
                }
                self.ptr = Some((l, o, e));
            }
            cmd::WRITE_DAQ => {
                let (l, o, e) = self.ptr.ok_or(ErrCode::Sequence)?;
                let (size, addr) = (p[2], u32_at(p, 4));
                if size == 0 || size > self.max_entry {
                    return Err(ErrCode::OutOfRange);
                }
                let odt = &mut self.daq[l].odts[o];
                let entry = odt.get_mut(e).ok_or(ErrCode::OutOfRange)?;
                *entry = Entry { addr, size };
                self.ptr = Some((l, o, e + 1));
            }
            cmd::SET_DAQ_LIST_MODE => {
                let mode = p[1];
                let (l, ev, pre, prio) = (u16_at(p, 2) as usize, u16_at(p, 4), p[6], p[7]);
                if mode & (daq_mode::DIRECTION_STIM | daq_mode::PID_OFF) != 0 {
                    return Err(ErrCode::ModeNotValid);
                }
                if ev as usize >= self.events.len() {
                    return Err(ErrCode::OutOfRange);
                }
                let list = self.daq.get_mut(l).ok_or(ErrCode::OutOfRange)?;
                if list.running {
                    return Err(ErrCode::DaqActive);
                }
                list.mode = mode & daq_mode::TIMESTAMP;
                list.event = ev;
                list.prescaler = pre.max(1);
                list.priority = prio;
            }
            cmd::GET_DAQ_LIST_MODE => {
                let list = self
                    .daq
                    .get(u16_at(p, 2) as usize)
                    .ok_or(ErrCode::OutOfRange)?;
                let mode = list.mode
                    | if list.running { daq_mode::RUNNING } else { 0 }
                    | if list.selected { daq_mode::SELECTED } else { 0 };
                let ev = list.event.to_le_bytes();
                res.extend_from_slice(&[mode, 0, 0, ev[0], ev[1], list.prescaler, list.priority]);
            }
            cmd::START_STOP_DAQ_LIST => {
                let (mode, l) = (p[1], u16_at(p, 2) as usize);
                if mode > 2 {
                    return Err(ErrCode::ModeNotValid);
                }
                let max_dto = self.max_dto as usize;
                let list = self.daq.get_mut(l).ok_or(ErrCode::OutOfRange)?;
                if mode != 0 {
                    check_fits(list, max_dto)?;
                }
                match mode {
                    0 => list.running = false,
                    1 => {
                        list.running = true;
                        list.count = 0;
                    }
                    _ => list.selected = true,
                }
                res.push(list.first_pid);
            }
            cmd::START_STOP_SYNCH => match p[1] {
                0 => self.daq.iter_mut().for_each(|l| {
                    l.running = false;
                    l.selected = false;
                }),
                1 | 2 => {
                    let start = p[1] == 1;
                    for l in self.daq.iter_mut().filter(|l| l.selected) {
                        l.running = start;
                        l.count = 0;
                        l.selected = false;
                    }
                }
                _ => return Err(ErrCode::ModeNotValid),
            },
            _ => return Err(ErrCode::CmdUnknown),
        }
        Ok(())
    }

    fn number_pids(&mut self) {
        let mut next = 0usize;
        for l in &mut self.daq {
            l.first_pid = next as u8;
            next += l.odts.len();
        }
    }

    fn read(&self, mem: &dyn Memory, addr: u32, n: usize, res: &mut Vec<u8>) -> Res {
        let at = res.len();
        res.resize(at + n, 0);
        let out = &mut res[at..];
        let inside = |base: u32, len: usize| {
            addr >= base && addr as u64 + n as u64 <= base as u64 + len as u64
        };
        if inside(IDENT_ADDR, self.ident.len()) {
            let i = (addr - IDENT_ADDR) as usize;
            out.copy_from_slice(&self.ident[i..i + n]);
            return Ok(());
        }
        if addr >= EVENT_NAME_ADDR && addr < EVENT_NAME_ADDR + 256 * self.events.len() as u32 {
            let ch = ((addr - EVENT_NAME_ADDR) / 256) as usize;
            let name = self.events[ch].0.as_bytes();
            let i = ((addr - EVENT_NAME_ADDR) % 256) as usize;
            if i + n > name.len() {
                return Err(ErrCode::AccessDenied);
            }
            out.copy_from_slice(&name[i..i + n]);
            return Ok(());
        }
        let page = if self.cal.holds(addr, n) {
            self.xcp_page
        } else {
            0
        };
        mem.read(page, addr, out)
    }

    fn write(&mut self, mem: &mut dyn Memory, addr: u32, data: &[u8]) -> Res {
        if !self.cal.holds(addr, data.len()) {
            self.stats.writes_refused += 1;
            return Err(ErrCode::AccessDenied);
        }
        if self.xcp_page != 0 {
            self.stats.writes_refused += 1;
            return Err(ErrCode::WriteProtected);
        }
        self.write_result(mem.write(addr, data))
    }

    fn write_result(&mut self, r: Res) -> Res {
        match r {
            Ok(()) => self.stats.writes += 1,
            Err(_) => self.stats.writes_refused += 1,
        }
        r
    }

    /// Samples every running DAQ list bound to `event` (after its
    /// prescaler) with the values `mem` holds now, `timestamp_us` in the
    /// first ODT's DTO when the list asks for it; `emit` gets each DTO
    /// (PID, timestamp, data), in ODT order. No allocation.
    pub fn sample(
        &mut self,
        event: u16,
        timestamp_us: u32,
        mem: &dyn Memory,
        emit: &mut dyn FnMut(&[u8]),
    ) {
        let mut buf = std::mem::take(&mut self.scratch);
        for l in self
            .daq
            .iter_mut()
            .filter(|l| l.running && l.event == event)
        {
            l.count = l.count.wrapping_add(1);
            if l.count < l.prescaler {
                continue;
            }
            l.count = 0;
            self.stats.daq_samples += 1;
            for (j, odt) in l.odts.iter().enumerate() {
                buf.clear();
                buf.push(l.first_pid.wrapping_add(j as u8));
                if j == 0 && l.mode & daq_mode::TIMESTAMP != 0 {
                    buf.extend_from_slice(&timestamp_us.to_le_bytes());
                }
                for e in odt {
                    let at = buf.len();
                    buf.resize(at + e.size as usize, 0);
                    if mem.read(0, e.addr, &mut buf[at..]).is_err() {
                        buf[at..].fill(0);
                        self.stats.read_failures += 1;
                    }
                }
                self.stats.dtos += 1;
                emit(&buf);
            }
        }
        self.scratch = buf;
    }
}

/// ODT sizes against MAX_DTO (the PID, the first ODT's timestamp).
fn check_fits(l: &DaqList, max_dto: usize) -> Res {
    for (j, odt) in l.odts.iter().enumerate() {
        let ts = if j == 0 && l.mode & daq_mode::TIMESTAMP != 0 {
            4
        } else {
            0
        };
        let bytes: usize = 1 + ts + odt.iter().map(|e| e.size as usize).sum::<usize>();
        if bytes > max_dto || odt.iter().any(|e| e.size == 0) {
            return Err(ErrCode::DaqConfig);
        }
    }
    Ok(())
}

/// The DTO lengths, bytes, of one sample of a DAQ list holding entries of
/// `sizes` bytes (in that order) with a timestamp in the first ODT, as a
/// master lays them out first fit: each entry into the first ODT with
/// room, a new ODT when none has; a DTO is the 1-byte PID, in ODT 0 the
/// 4-byte timestamp, then its entries, at most `max_dto` bytes. (XCP
/// does not split an entry across ODTs.) `Err` names the entry that fits
/// no ODT; at most [`MAX_ODTS`] ODTs.
pub fn dto_lengths(sizes: &[usize], max_dto: usize) -> Result<Vec<usize>, String> {
    let mut room: Vec<usize> = Vec::new();
    for (i, &n) in sizes.iter().enumerate() {
        if n == 0 || 1 + n > max_dto {
            return Err(format!(
                "entry {i} of {n} bytes does not fit a DTO of {max_dto} bytes with its PID"
            ));
        }
        match room.iter_mut().find(|r| **r >= n) {
            Some(r) => *r -= n,
            None => {
                if room.is_empty() {
                    // ODT 0 holds the timestamp; an entry too big for it
                    // opens ODT 1 and leaves ODT 0 to smaller ones.
                    room.push(max_dto.saturating_sub(1 + 4));
                    if room[0] >= n {
                        room[0] -= n;
                        continue;
                    }
                }
                room.push(max_dto - 1 - n);
            }
        }
    }
    if room.len() > MAX_ODTS {
        return Err(format!("{} ODTs (at most {MAX_ODTS})", room.len()));
    }
    Ok(room.iter().map(|r| max_dto - r).collect())
}

/// The slave's clock: the process's monotonic clock
/// ([`amb_rt::monotonic_ns`]) in µs, wrapping at 2^32.
pub fn clock_us() -> u32 {
    (amb_rt::monotonic_ns() / 1000) as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::desc::{Event, Transport};

    struct Mem([u8; 16]);

    impl Memory for Mem {
        fn read(&self, _page: u8, addr: u32, out: &mut [u8]) -> Result<(), ErrCode> {
            let i = addr as usize;
            let b = self.0.get(i..i + out.len()).ok_or(ErrCode::AccessDenied)?;
            out.copy_from_slice(b);
            Ok(())
        }
        fn write(&mut self, addr: u32, data: &[u8]) -> Result<(), ErrCode> {
            if data.iter().any(|&b| b > 100) {
                return Err(ErrCode::OutOfRange);
            }
            self.0[addr as usize..addr as usize + data.len()].copy_from_slice(data);
            Ok(())
        }
        fn restore_reference(&mut self) -> Result<(), ErrCode> {
            Ok(())
        }
    }

    fn slave(max_dto: u16) -> Slave {
        Slave::new(&Description {
            module: "t".into(),
            comment: String::new(),
            ident: "t_ctrl".into(),
            measurements: vec![],
            characteristics: vec![],
            events: vec![Event {
                name: "tick".into(),
                short_name: "tick".into(),
                channel: 0,
                cycle_ns: 100_000,
            }],
            cal_segment: Segment {
                address: 8,
                size: 8,
            },
            transport: Transport::Udp {
                host: std::net::Ipv4Addr::LOCALHOST,
                port: 1,
            },
            max_cto: 16,
            max_dto,
        })
    }

    fn cmd(s: &mut Slave, m: &mut Mem, p: &[u8]) -> Vec<u8> {
        let mut r = Vec::new();
        s.command(p, m, &mut r);
        r
    }

    #[test]
    fn nothing_is_answered_before_connect_and_connect_says_the_sizes() {
        let (mut s, mut m) = (slave(20), Mem([0; 16]));
        assert!(cmd(&mut s, &mut m, &[cmd::GET_STATUS]).is_empty());
        let r = cmd(&mut s, &mut m, &[cmd::CONNECT, 0]);
        assert_eq!(r, [0xFF, 0x05, 0x80, 16, 20, 0, 1, 1]);
        assert_eq!(cmd(&mut s, &mut m, &[cmd::SYNCH]), [0xFE, 0x00]);
    }

    #[test]
    fn every_optional_command_the_a2l_lists_is_answered() {
        let (mut s, mut m) = (slave(20), Mem([0; 16]));
        cmd(&mut s, &mut m, &[cmd::CONNECT, 0]);
        for (name, code) in crate::proto::OPTIONAL_CMDS {
            let mut p = [0u8; 8];
            p[0] = *code;
            let r = cmd(&mut s, &mut m, &p);
            assert_ne!(r, [0xFE, ErrCode::CmdUnknown as u8], "{name}");
            assert_ne!(r, [0xFE, ErrCode::CmdSyntax as u8], "{name}");
        }
        assert_eq!(
            cmd(&mut s, &mut m, &[cmd::BUILD_CHECKSUM, 0, 0, 0, 0, 0, 0, 0]),
            [0xFE, 0x20]
        );
    }

    #[test]
    fn writes_outside_the_segment_or_its_limits_change_nothing() {
        let (mut s, mut m) = (slave(20), Mem([7; 16]));
        cmd(&mut s, &mut m, &[cmd::CONNECT, 0]);
        // SHORT_DOWNLOAD 1 byte at 4: outside the segment [8, 16).
        let r = cmd(
            &mut s,
            &mut m,
            &[cmd::SHORT_DOWNLOAD, 1, 0, 0, 4, 0, 0, 0, 9],
        );
        assert_eq!(r, [0xFE, ErrCode::AccessDenied as u8]);
        let r = cmd(
            &mut s,
            &mut m,
            &[cmd::SHORT_DOWNLOAD, 1, 0, 0, 8, 0, 0, 0, 200],
        );
        assert_eq!(r, [0xFE, ErrCode::OutOfRange as u8]);
        assert_eq!(m.0, [7; 16]);
        let r = cmd(
            &mut s,
            &mut m,
            &[cmd::SHORT_DOWNLOAD, 1, 0, 0, 8, 0, 0, 0, 9],
        );
        assert_eq!(r, [0xFF]);
        assert_eq!(m.0[8], 9);
        assert_eq!(s.stats().writes_refused, 2);
    }

    #[test]
    fn dto_lengths_pack_first_fit_with_the_timestamp_in_odt_0() {
        // Classic CAN: ODT 0 has 3 bytes after PID and timestamp.
        assert_eq!(dto_lengths(&[4, 2, 2], 8), Ok(vec![7, 7]));
        assert_eq!(dto_lengths(&[2, 4, 4], 8), Ok(vec![7, 5, 5]));
        assert_eq!(
            dto_lengths(&[8], 8).unwrap_err(),
            "entry 0 of 8 bytes does not fit a DTO of 8 bytes with its PID"
        );
        // CAN FD: 59 bytes in ODT 0, 63 in the others.
        assert_eq!(dto_lengths(&[8; 7], 64), Ok(vec![61]));
        assert_eq!(dto_lengths(&[8; 8], 64), Ok(vec![61, 9]));
        assert_eq!(dto_lengths(&[], 64), Ok(vec![]));
    }

    #[test]
    fn daq_is_configured_in_sequence_and_samples_two_odts_with_one_timestamp() {
        let (mut s, mut m) = (slave(8), Mem(core::array::from_fn(|i| i as u8)));
        cmd(&mut s, &mut m, &[cmd::CONNECT, 0]);
        let err = |e: ErrCode| vec![0xFE, e as u8];
        assert_eq!(
            cmd(&mut s, &mut m, &[cmd::ALLOC_ODT, 0, 0, 0, 1]),
            err(ErrCode::Sequence)
        );
        for p in [
            &[cmd::FREE_DAQ][..],
            &[cmd::ALLOC_DAQ, 0, 1, 0],
            &[cmd::ALLOC_ODT, 0, 0, 0, 2],
            &[cmd::ALLOC_ODT_ENTRY, 0, 0, 0, 0, 1],
            &[cmd::ALLOC_ODT_ENTRY, 0, 0, 0, 1, 1],
            &[cmd::SET_DAQ_PTR, 0, 0, 0, 0, 0],
            &[cmd::WRITE_DAQ, 0xFF, 2, 0, 4, 0, 0, 0],
            &[cmd::SET_DAQ_PTR, 0, 0, 0, 1, 0],
            &[cmd::WRITE_DAQ, 0xFF, 6, 0, 10, 0, 0, 0],
            &[cmd::SET_DAQ_LIST_MODE, 0x10, 0, 0, 0, 0, 1, 0],
        ] {
            assert_eq!(cmd(&mut s, &mut m, p)[0], 0xFF, "{p:02x?}");
        }
        // ALLOC_DAQ after the ODTs: out of sequence.
        assert_eq!(
            cmd(&mut s, &mut m, &[cmd::ALLOC_DAQ, 0, 1, 0]),
            err(ErrCode::Sequence)
        );
        assert_eq!(
            cmd(&mut s, &mut m, &[cmd::START_STOP_DAQ_LIST, 2, 0, 0]),
            [0xFF, 0]
        );
        assert_eq!(cmd(&mut s, &mut m, &[cmd::START_STOP_SYNCH, 1]), [0xFF]);
        assert!(s.daq_running());
        let mut dtos = Vec::new();
        s.sample(0, 0x0403_0201, &m, &mut |d| dtos.push(d.to_vec()));
        // ODT 0: PID 0, the timestamp, bytes 4..6; ODT 1: PID 1, bytes 10..16.
        assert_eq!(
            dtos,
            [vec![0, 1, 2, 3, 4, 4, 5], vec![1, 10, 11, 12, 13, 14, 15]]
        );
        // Too big for MAX_DTO 8 with the timestamp: refused at start.
        cmd(&mut s, &mut m, &[cmd::START_STOP_SYNCH, 0]);
        cmd(&mut s, &mut m, &[cmd::SET_DAQ_PTR, 0, 0, 0, 0, 0]);
        cmd(&mut s, &mut m, &[cmd::WRITE_DAQ, 0xFF, 4, 0, 0, 0, 0, 0]);
        assert_eq!(
            cmd(&mut s, &mut m, &[cmd::START_STOP_DAQ_LIST, 1, 0, 0]),
            err(ErrCode::DaqConfig)
        );
    }
}
