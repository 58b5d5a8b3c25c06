//! A small XCP-on-UDP slave for trying a master against (`cargo run
//! --release -p amb-xcp --example udp_slave -- 127.0.0.1:5555`).
//!
//! Event 0 (`tick`) fires every 100 µs (by `sleep`: late ones catch up).
//! Memory:
//! - `0x0001_0000` u32 `tick`: +1 at each event;
//! - `0x0001_0008` f64 `sine`: sin(2 pi 10 Hz t);
//! - `0x0001_0010` f64 `gain_times_tick`: `gain * tick`;
//! - calibration segment `0x0002_0000`, 16 bytes: f64 `gain` at
//!   `0x0002_0000` (limits 0..100, starts at 1), f64 `offset` at
//!   `0x0002_0008` (limits -1..1, starts at 0).
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use amb_xcp::desc::*;
use amb_xcp::{ErrCode, Memory, Slave, UdpTransport};

struct Mem {
    tick: u32,
    sine: f64,
    cal: [f64; 2],
    reference: [f64; 2],
    limits: [(f64, f64); 2],
}

impl Mem {
    fn meas(&self) -> [u8; 24] {
        let mut b = [0u8; 24];
        b[0..4].copy_from_slice(&self.tick.to_le_bytes());
        b[8..16].copy_from_slice(&self.sine.to_le_bytes());
        b[16..24].copy_from_slice(&(self.cal[0] * self.tick as f64).to_le_bytes());
        b
    }
}

impl Memory for Mem {
    fn read(&self, page: u8, addr: u32, out: &mut [u8]) -> Result<(), ErrCode> {
        let (base, bytes): (u32, Vec<u8>) = if (0x1_0000..0x1_0018).contains(&addr) {
            (0x1_0000, self.meas().to_vec())
        } else if (0x2_0000..0x2_0010).contains(&addr) {
            let c = if page == 1 { self.reference } else { self.cal };
            (0x2_0000, c.iter().flat_map(|v| v.to_le_bytes()).collect())
        } else {
            return Err(ErrCode::AccessDenied);
        };
        let i = (addr - base) as usize;
        let src = bytes.get(i..i + out.len()).ok_or(ErrCode::AccessDenied)?;
        out.copy_from_slice(src);
        Ok(())
    }

    fn write(&mut self, addr: u32, data: &[u8]) -> Result<(), ErrCode> {
        let i = (addr - 0x2_0000) as usize;
        if !i.is_multiple_of(8) || !data.len().is_multiple_of(8) {
            return Err(ErrCode::AccessDenied);
        }
        let mut next = self.cal;
        for (k, chunk) in data.chunks(8).enumerate() {
            let v = f64::from_le_bytes(chunk.try_into().unwrap());
            let (lo, hi) = self.limits[i / 8 + k];
            if !(lo..=hi).contains(&v) {
                return Err(ErrCode::OutOfRange);
            }
            next[i / 8 + k] = v;
        }
        self.cal = next;
        Ok(())
    }

    fn restore_reference(&mut self) -> Result<(), ErrCode> {
        self.cal = self.reference;
        Ok(())
    }
}

fn main() {
    let addr: SocketAddr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "127.0.0.1:5555".into())
        .parse()
        .expect("ADDR:PORT");
    let desc = Description {
        module: "udp_slave".into(),
        comment: "amb-xcp example".into(),
        ident: "udp_slave".into(),
        measurements: vec![],
        characteristics: vec![],
        events: vec![Event {
            name: "tick".into(),
            short_name: "tick".into(),
            channel: 0,
            cycle_ns: 100_000,
        }],
        cal_segment: Segment {
            address: 0x2_0000,
            size: 16,
        },
        transport: Transport::Udp {
            host: std::net::Ipv4Addr::LOCALHOST,
            port: addr.port(),
        },
        max_cto: 255,
        max_dto: 1400,
    };
    let mut slave = Slave::new(&desc);
    let mut tl = UdpTransport::bind(addr).expect("bind");
    let mut mem = Mem {
        tick: 0,
        sine: 0.0,
        cal: [1.0, 0.0],
        reference: [1.0, 0.0],
        limits: [(0.0, 100.0), (-1.0, 1.0)],
    };
    eprintln!("udp_slave: listening on {}", tl.local_addr());
    let t0 = Instant::now();
    let period = Duration::from_micros(100);
    let mut next = t0 + period;
    loop {
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        next += period;
        mem.tick += 1;
        mem.sine = (2.0 * std::f64::consts::PI * 10.0 * mem.tick as f64 * 1e-4).sin() + mem.cal[1];
        slave.sample(0, amb_xcp::slave::clock_us(), &mem, &mut |d| tl.send_dto(d));
        if mem.tick.is_multiple_of(10) {
            tl.flush();
            tl.poll(&mut slave, &mut mem).expect("poll");
        }
    }
}
