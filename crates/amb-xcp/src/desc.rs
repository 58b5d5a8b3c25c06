//! What a slave holds, described once: its measurements, characteristics,
//! DAQ events, calibration segment and transport. The slave serves memory
//! by these addresses; the A2L ([`crate::a2l`]) is written from the same
//! description, so the two cannot disagree.
use std::net::Ipv4Addr;

/// The type of a value in the slave's memory (little-endian, Intel byte
/// order, as the A2L's `BYTE_ORDER MSB_LAST` says).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum XcpType {
    /// Unsigned 8 bit.
    U8,
    /// Signed 8 bit.
    I8,
    /// Unsigned 16 bit.
    U16,
    /// Signed 16 bit.
    I16,
    /// Unsigned 32 bit.
    U32,
    /// Signed 32 bit.
    I32,
    /// Unsigned 64 bit.
    U64,
    /// Signed 64 bit.
    I64,
    /// IEEE 754 single.
    F32,
    /// IEEE 754 double.
    F64,
}

impl XcpType {
    /// Bytes.
    pub const fn size(self) -> usize {
        match self {
            XcpType::U8 | XcpType::I8 => 1,
            XcpType::U16 | XcpType::I16 => 2,
            XcpType::U32 | XcpType::I32 | XcpType::F32 => 4,
            XcpType::U64 | XcpType::I64 | XcpType::F64 => 8,
        }
    }

    /// The A2L datatype keyword (`UBYTE`, ..., `FLOAT64_IEEE`).
    pub const fn a2l_name(self) -> &'static str {
        match self {
            XcpType::U8 => "UBYTE",
            XcpType::I8 => "SBYTE",
            XcpType::U16 => "UWORD",
            XcpType::I16 => "SWORD",
            XcpType::U32 => "ULONG",
            XcpType::I32 => "SLONG",
            XcpType::U64 => "A_UINT64",
            XcpType::I64 => "A_INT64",
            XcpType::F32 => "FLOAT32_IEEE",
            XcpType::F64 => "FLOAT64_IEEE",
        }
    }

    /// The value of `bytes` (little-endian, `bytes.len() == self.size()`)
    /// as f64 (64-bit integers above 2^53 round).
    pub fn decode(self, b: &[u8]) -> f64 {
        let a = |n: usize| -> [u8; 8] {
            let mut x = [0u8; 8];
            x[..n].copy_from_slice(&b[..n]);
            x
        };
        match self {
            XcpType::U8 => b[0] as f64,
            XcpType::I8 => b[0] as i8 as f64,
            XcpType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            XcpType::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            XcpType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            XcpType::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            XcpType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            XcpType::U64 => u64::from_le_bytes(a(8)) as f64,
            XcpType::I64 => i64::from_le_bytes(a(8)) as f64,
            XcpType::F64 => f64::from_le_bytes(a(8)),
        }
    }
}

/// A measured variable (an A2L `MEASUREMENT`), read by UPLOAD or sampled
/// into DAQ lists.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// A2L identifier: letters, digits, `_` and `.`, e.g. `disp_x1_m`.
    pub name: String,
    /// One line for the tool's tooltip.
    pub comment: String,
    /// Physical unit (`m`, `A`, `` for counts).
    pub unit: String,
    /// Type in memory.
    pub ty: XcpType,
    /// Address in the slave's memory (address extension 0).
    pub address: u32,
    /// Lower limit of the physical value.
    pub min: f64,
    /// Upper limit of the physical value.
    pub max: f64,
    /// The event channel whose tick the value is consistent at (the A2L's
    /// `FIXED_EVENT_LIST`): the loop's own tick.
    pub event: u16,
}

/// A calibration parameter (an A2L `CHARACTERISTIC` of kind `VALUE`):
/// written by DOWNLOAD, checked against `min..=max` and the owner's own
/// rules before anything changes.
#[derive(Clone, Debug, PartialEq)]
pub struct Characteristic {
    /// A2L identifier, e.g. `axis.x1.kp_a_per_m` (the controller file's key).
    pub name: String,
    /// One line for the tool's tooltip.
    pub comment: String,
    /// Physical unit.
    pub unit: String,
    /// Type in memory.
    pub ty: XcpType,
    /// Address, inside the calibration segment.
    pub address: u32,
    /// Lower limit (the A2L's `LowerLimit`; a DOWNLOAD below is refused).
    pub min: f64,
    /// Upper limit.
    pub max: f64,
}

/// A DAQ event channel: a point in the slave's code where DAQ lists bound
/// to it are sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Name, e.g. `loop_tick`.
    pub name: String,
    /// Short name (at most 8 characters; the A2L's short name).
    pub short_name: String,
    /// Channel number, from 0.
    pub channel: u16,
    /// Nominal cycle, ns (0: sporadic).
    pub cycle_ns: u64,
}

/// A memory segment, `[address, address + size)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    /// First address.
    pub address: u32,
    /// Bytes.
    pub size: u32,
}

impl Segment {
    /// Whether `[addr, addr + len)` lies inside.
    pub fn holds(&self, addr: u32, len: usize) -> bool {
        let end = addr as u64 + len as u64;
        addr >= self.address && end <= self.address as u64 + self.size as u64
    }
}

/// The transport the A2L's `IF_DATA XCP` describes.
#[derive(Clone, Debug, PartialEq)]
pub enum Transport {
    /// XCP on Ethernet over UDP/IP.
    Udp {
        /// The slave's address.
        host: Ipv4Addr,
        /// Its port.
        port: u16,
    },
    /// XCP on CAN (classic, or CAN FD with `max_dlc` 64).
    Can {
        /// The interface the slave listens on (for the docs; not in the A2L).
        interface: String,
        /// Master to slave identifier (11-bit, or 29-bit with bit 31 set).
        cmd_id: u32,
        /// Slave to master identifier (responses, events and DTOs).
        resp_id: u32,
        /// Nominal bit rate, bit/s.
        baudrate: u32,
        /// CAN FD (data field up to 64 bytes) with this data-phase bit
        /// rate, bit/s; `None`: classic CAN.
        fd_data_baudrate: Option<u32>,
    },
}

/// Everything the slave offers.
#[derive(Clone, Debug, PartialEq)]
pub struct Description {
    /// The A2L's `MODULE` name (letters, digits, `_`).
    pub module: String,
    /// One line about it.
    pub comment: String,
    /// The identification `GET_ID` type 1 returns (the A2L's file name
    /// without `.a2l`, as XCPlite does), and the A2L's `EPK`.
    pub ident: String,
    /// Measurements, in address order.
    pub measurements: Vec<Measurement>,
    /// Characteristics, in address order.
    pub characteristics: Vec<Characteristic>,
    /// DAQ event channels, in channel order.
    pub events: Vec<Event>,
    /// The calibration segment: every characteristic lies inside, and
    /// only it can be written.
    pub cal_segment: Segment,
    /// The transport.
    pub transport: Transport,
    /// Largest command/response packet, bytes.
    pub max_cto: u8,
    /// Largest data transfer packet, bytes.
    pub max_dto: u16,
}
