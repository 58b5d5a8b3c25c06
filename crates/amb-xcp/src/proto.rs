//! The XCP protocol layer's numbers (ASAM MCD-1 XCP 1.x, part 2): packet
//! identifiers, command codes, error codes, bits.

/// Packet identifiers of what the slave sends.
pub mod pid {
    /// Positive response.
    pub const RES: u8 = 0xFF;
    /// Error.
    pub const ERR: u8 = 0xFE;
    /// Event.
    pub const EV: u8 = 0xFD;
    /// Service request.
    pub const SERV: u8 = 0xFC;
}

/// Command codes (the first byte of a command packet).
pub mod cmd {
    #![allow(missing_docs)]
    pub const CONNECT: u8 = 0xFF;
    pub const DISCONNECT: u8 = 0xFE;
    pub const GET_STATUS: u8 = 0xFD;
    pub const SYNCH: u8 = 0xFC;
    pub const GET_COMM_MODE_INFO: u8 = 0xFB;
    pub const GET_ID: u8 = 0xFA;
    pub const SET_REQUEST: u8 = 0xF9;
    pub const GET_SEED: u8 = 0xF8;
    pub const UNLOCK: u8 = 0xF7;
    pub const SET_MTA: u8 = 0xF6;
    pub const UPLOAD: u8 = 0xF5;
    pub const SHORT_UPLOAD: u8 = 0xF4;
    pub const BUILD_CHECKSUM: u8 = 0xF3;
    pub const TRANSPORT_LAYER_CMD: u8 = 0xF2;
    pub const USER_CMD: u8 = 0xF1;
    pub const DOWNLOAD: u8 = 0xF0;
    pub const DOWNLOAD_NEXT: u8 = 0xEF;
    pub const DOWNLOAD_MAX: u8 = 0xEE;
    pub const SHORT_DOWNLOAD: u8 = 0xED;
    pub const MODIFY_BITS: u8 = 0xEC;
    pub const SET_CAL_PAGE: u8 = 0xEB;
    pub const GET_CAL_PAGE: u8 = 0xEA;
    pub const GET_PAG_PROCESSOR_INFO: u8 = 0xE9;
    pub const GET_SEGMENT_INFO: u8 = 0xE8;
    pub const GET_PAGE_INFO: u8 = 0xE7;
    pub const SET_SEGMENT_MODE: u8 = 0xE6;
    pub const GET_SEGMENT_MODE: u8 = 0xE5;
    pub const COPY_CAL_PAGE: u8 = 0xE4;
    pub const CLEAR_DAQ_LIST: u8 = 0xE3;
    pub const SET_DAQ_PTR: u8 = 0xE2;
    pub const WRITE_DAQ: u8 = 0xE1;
    pub const SET_DAQ_LIST_MODE: u8 = 0xE0;
    pub const GET_DAQ_LIST_MODE: u8 = 0xDF;
    pub const START_STOP_DAQ_LIST: u8 = 0xDE;
    pub const START_STOP_SYNCH: u8 = 0xDD;
    pub const GET_DAQ_CLOCK: u8 = 0xDC;
    pub const READ_DAQ: u8 = 0xDB;
    pub const GET_DAQ_PROCESSOR_INFO: u8 = 0xDA;
    pub const GET_DAQ_RESOLUTION_INFO: u8 = 0xD9;
    pub const GET_DAQ_LIST_INFO: u8 = 0xD8;
    pub const GET_DAQ_EVENT_INFO: u8 = 0xD7;
    pub const FREE_DAQ: u8 = 0xD6;
    pub const ALLOC_DAQ: u8 = 0xD5;
    pub const ALLOC_ODT: u8 = 0xD4;
    pub const ALLOC_ODT_ENTRY: u8 = 0xD3;
}

/// An XCP error code (the second byte of an `ERR` packet).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ErrCode {
    /// Command processor synchronisation (the answer to SYNCH).
    CmdSynch = 0x00,
    /// Command was not executed: busy.
    CmdBusy = 0x10,
    /// Command rejected because DAQ is running.
    DaqActive = 0x11,
    /// Unknown command or not implemented optional command.
    CmdUnknown = 0x20,
    /// Command syntax invalid.
    CmdSyntax = 0x21,
    /// Command syntax valid but command parameter(s) out of range.
    OutOfRange = 0x22,
    /// The memory location is write protected.
    WriteProtected = 0x23,
    /// The memory location is not accessible.
    AccessDenied = 0x24,
    /// Access denied, seed and key are required.
    AccessLocked = 0x25,
    /// Selected page not available.
    PageNotValid = 0x26,
    /// Selected page mode not available.
    ModeNotValid = 0x27,
    /// Selected segment not valid.
    SegmentNotValid = 0x28,
    /// Sequence error.
    Sequence = 0x29,
    /// DAQ configuration not valid.
    DaqConfig = 0x2A,
    /// Memory overflow error.
    MemoryOverflow = 0x30,
    /// Generic error.
    Generic = 0x31,
}

impl ErrCode {
    /// The specification's name, e.g. `ERR_OUT_OF_RANGE`.
    pub const fn name(self) -> &'static str {
        match self {
            ErrCode::CmdSynch => "ERR_CMD_SYNCH",
            ErrCode::CmdBusy => "ERR_CMD_BUSY",
            ErrCode::DaqActive => "ERR_DAQ_ACTIVE",
            ErrCode::CmdUnknown => "ERR_CMD_UNKNOWN",
            ErrCode::CmdSyntax => "ERR_CMD_SYNTAX",
            ErrCode::OutOfRange => "ERR_OUT_OF_RANGE",
            ErrCode::WriteProtected => "ERR_WRITE_PROTECTED",
            ErrCode::AccessDenied => "ERR_ACCESS_DENIED",
            ErrCode::AccessLocked => "ERR_ACCESS_LOCKED",
            ErrCode::PageNotValid => "ERR_PAGE_NOT_VALID",
            ErrCode::ModeNotValid => "ERR_MODE_NOT_VALID",
            ErrCode::SegmentNotValid => "ERR_SEGMENT_NOT_VALID",
            ErrCode::Sequence => "ERR_SEQUENCE",
            ErrCode::DaqConfig => "ERR_DAQ_CONFIG",
            ErrCode::MemoryOverflow => "ERR_MEMORY_OVERFLOW",
            ErrCode::Generic => "ERR_GENERIC",
        }
    }
}

/// CONNECT's RESOURCE byte.
pub mod resource {
    /// Calibration and paging.
    pub const CAL_PAG: u8 = 0x01;
    /// Data acquisition.
    pub const DAQ: u8 = 0x04;
}

/// GET_STATUS's session status bits.
pub mod session {
    /// At least one DAQ list runs.
    pub const DAQ_RUNNING: u8 = 0x40;
}

/// SET_DAQ_LIST_MODE's mode bits.
pub mod daq_mode {
    /// Direction STIM (not supported).
    pub const DIRECTION_STIM: u8 = 0x02;
    /// Timestamp in the first ODT's DTO.
    pub const TIMESTAMP: u8 = 0x10;
    /// No identification field (not supported).
    pub const PID_OFF: u8 = 0x20;
    /// Running (GET_DAQ_LIST_MODE's answer).
    pub const RUNNING: u8 = 0x40;
    /// Selected (GET_DAQ_LIST_MODE's answer).
    pub const SELECTED: u8 = 0x01;
}

/// The timestamp unit codes (GET_DAQ_RESOLUTION_INFO, the A2L).
pub mod ts_unit {
    /// 1 µs.
    pub const UNIT_1US: u8 = 3;
}

/// The optional commands the slave implements: the A2L's `OPTIONAL_CMD`
/// names and their codes (the mandatory CONNECT, DISCONNECT, GET_STATUS
/// and SYNCH are not listed: the XCP A2ML has no names for them).
pub const OPTIONAL_CMDS: &[(&str, u8)] = &[
    ("GET_COMM_MODE_INFO", cmd::GET_COMM_MODE_INFO),
    ("GET_ID", cmd::GET_ID),
    ("SET_MTA", cmd::SET_MTA),
    ("UPLOAD", cmd::UPLOAD),
    ("SHORT_UPLOAD", cmd::SHORT_UPLOAD),
    ("DOWNLOAD", cmd::DOWNLOAD),
    ("SHORT_DOWNLOAD", cmd::SHORT_DOWNLOAD),
    ("SET_CAL_PAGE", cmd::SET_CAL_PAGE),
    ("GET_CAL_PAGE", cmd::GET_CAL_PAGE),
    ("GET_PAG_PROCESSOR_INFO", cmd::GET_PAG_PROCESSOR_INFO),
    ("GET_SEGMENT_INFO", cmd::GET_SEGMENT_INFO),
    ("GET_PAGE_INFO", cmd::GET_PAGE_INFO),
    ("COPY_CAL_PAGE", cmd::COPY_CAL_PAGE),
    ("SET_DAQ_PTR", cmd::SET_DAQ_PTR),
    ("WRITE_DAQ", cmd::WRITE_DAQ),
    ("SET_DAQ_LIST_MODE", cmd::SET_DAQ_LIST_MODE),
    ("GET_DAQ_LIST_MODE", cmd::GET_DAQ_LIST_MODE),
    ("START_STOP_DAQ_LIST", cmd::START_STOP_DAQ_LIST),
    ("START_STOP_SYNCH", cmd::START_STOP_SYNCH),
    ("GET_DAQ_CLOCK", cmd::GET_DAQ_CLOCK),
    ("GET_DAQ_PROCESSOR_INFO", cmd::GET_DAQ_PROCESSOR_INFO),
    ("GET_DAQ_RESOLUTION_INFO", cmd::GET_DAQ_RESOLUTION_INFO),
    ("GET_DAQ_EVENT_INFO", cmd::GET_DAQ_EVENT_INFO),
    ("FREE_DAQ", cmd::FREE_DAQ),
    ("ALLOC_DAQ", cmd::ALLOC_DAQ),
    ("ALLOC_ODT", cmd::ALLOC_ODT),
    ("ALLOC_ODT_ENTRY", cmd::ALLOC_ODT_ENTRY),
];
