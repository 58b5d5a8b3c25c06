//! An ASAM XCP slave for the controller process.
//!
//! - [`desc`]: the measurements, characteristics, events and segment the
//!   slave serves, described once;
//! - [`a2l`]: the A2L (ASAM MCD-2 MC 1.7) written from that description;
//! - [`proto`]: the protocol's numbers;
//! - [`slave`]: the protocol layer (commands, dynamic DAQ), over memory
//!   its owner serves ([`slave::Memory`]);
//! - [`eth`]: XCP on Ethernet over UDP;
//! - [`endpoint`]: `udp:ADDR:PORT` or `can:IFACE`;
//! - [`master`]: a small UDP master that runs one DAQ list (the jitter
//!   test's load; the tests' independent master is pyxcp).
pub mod a2l;
pub mod can;
pub mod desc;
pub mod endpoint;
pub mod eth;
pub mod master;
pub mod proto;
pub mod slave;

pub use desc::{Characteristic, Description, Event, Measurement, Segment, Transport, XcpType};
pub use endpoint::Endpoint;
pub use eth::UdpTransport;
pub use proto::ErrCode;
pub use slave::{Memory, Slave, SlaveStats};
