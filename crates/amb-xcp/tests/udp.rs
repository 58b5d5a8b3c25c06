//! The slave over UDP on loopback against the crate's own small master:
//! the DAQ list configured, every sample delivered with no counter gap, a
//! refused write, and a master that vanishes let go.
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use amb_xcp::desc::*;
use amb_xcp::master::{MasterError, UdpMaster};
use amb_xcp::{ErrCode, Memory, Slave, UdpTransport};

struct Mem([u8; 64]);

impl Memory for Mem {
    fn read(&self, _page: u8, addr: u32, out: &mut [u8]) -> Result<(), ErrCode> {
        let i = addr as usize;
        out.copy_from_slice(self.0.get(i..i + out.len()).ok_or(ErrCode::AccessDenied)?);
        Ok(())
    }
    fn write(&mut self, _addr: u32, _data: &[u8]) -> Result<(), ErrCode> {
        Err(ErrCode::OutOfRange)
    }
    fn restore_reference(&mut self) -> Result<(), ErrCode> {
        Ok(())
    }
}

fn desc() -> Description {
    Description {
        module: "t".into(),
        comment: String::new(),
        ident: "t".into(),
        measurements: vec![],
        characteristics: vec![],
        events: vec![Event {
            name: "tick".into(),
            short_name: "tick".into(),
            channel: 0,
            cycle_ns: 1_000_000,
        }],
        cal_segment: Segment {
            address: 32,
            size: 32,
        },
        transport: Transport::Udp {
            host: std::net::Ipv4Addr::LOCALHOST,
            port: 0,
        },
        max_cto: 255,
        max_dto: 40,
    }
}

/// A slave thread: `events` events once DAQ runs (every 200 µs; gives up
/// 3 s after the first), commands polled between; returns the slave's and
/// the transport's counts.
fn slave_thread(
    events: u32,
) -> (
    std::net::SocketAddr,
    std::thread::JoinHandle<(amb_xcp::SlaveStats, amb_xcp::eth::EthStats)>,
    Arc<AtomicBool>,
) {
    let mut tl = UdpTransport::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let addr = tl.local_addr();
    let started = Arc::new(AtomicBool::new(false));
    let st = started.clone();
    let h = std::thread::spawn(move || {
        let mut s = Slave::new(&desc());
        let mut m = Mem([0; 64]);
        let mut n = 0u32;
        let mut since: Option<std::time::Instant> = None;
        while n < events && since.is_none_or(|t| t.elapsed() < Duration::from_secs(3)) {
            if s.daq_running() {
                since.get_or_insert_with(std::time::Instant::now);
                st.store(true, Ordering::Release);
                n += 1;
                m.0[0..4].copy_from_slice(&n.to_le_bytes());
                s.sample(0, n, &m, &mut |d| tl.send_dto(d));
                tl.flush();
            }
            tl.poll(&mut s, &mut m).unwrap();
            std::thread::sleep(Duration::from_micros(200));
        }
        // Let the master's last commands in.
        for _ in 0..50 {
            tl.poll(&mut s, &mut m).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        (s.stats(), tl.stats())
    });
    (addr, h, started)
}

#[test]
fn a_daq_list_delivers_every_sample_in_two_odts_and_a_refused_write_says_why() {
    let (addr, h, _) = slave_thread(2000);
    let mut m = UdpMaster::connect(addr, Duration::from_secs(2)).unwrap();
    match m.request(&[0xED, 1, 0, 0, 32, 0, 0, 0, 9]) {
        Err(MasterError::Refused { cmd: 0xED, code }) => {
            assert_eq!(code, ErrCode::OutOfRange as u8)
        }
        r => panic!("{r:?}"),
    }
    // 4 + 32 bytes: two ODTs at MAX_DTO 40 (PID, timestamp).
    m.start_daq(0, &[(0, 4), (4, 32)]).unwrap();
    let done = h;
    let count = m.receive_until(&|| done.is_finished()).unwrap();
    let (s, _) = done.join().unwrap();
    assert_eq!(s.daq_samples, 2000);
    assert_eq!(count.samples, 2000, "{count:?}");
    assert_eq!(count.dtos, 4000, "{count:?}");
    assert_eq!(count.ctr_gaps, 0);
}

#[test]
fn a_master_that_vanishes_is_let_go_and_the_next_one_is_served() {
    let (addr, h, started) = slave_thread(20_000);
    {
        let mut m = UdpMaster::connect(addr, Duration::from_secs(2)).unwrap();
        m.start_daq(0, &[(0, 4)]).unwrap();
        // `started`: the slave samples.
        while !started.load(Ordering::Acquire) {
            std::thread::sleep(Duration::from_millis(5));
        }
        // Dropped without DISCONNECT: its port closes.
    }
    std::thread::sleep(Duration::from_millis(100));
    let mut next = UdpMaster::connect(addr, Duration::from_secs(2)).unwrap();
    let r = next.request(&[0xF4, 4, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(r.len(), 5, "SHORT_UPLOAD of 4 bytes");
    drop(next);
    let (s, e) = h.join().unwrap();
    assert!(e.masters_lost >= 1, "{e:?}");
    assert!(
        s.daq_samples < 3000,
        "DAQ stopped with the first master: {s:?}"
    );
}
