//! The one conformance suite of the link contract (see the crate docs),
//! run over every implementation: inproc, iceoryx2, CAN and CAN FD (the
//! CAN ones on a real vcan, inside `hil/vcan-guest` on a kernel without
//! CAN; elsewhere they print SKIPPED).
//!
//! Every link runs the same lockstep exchange: the plant end sends sample
//! k, the controller end answers it with a command computed from what it
//! received, the plant waits for that answer and resends sample k when it
//! does not come (as the plant loop does). The suite checks, the same way
//! for every link:
//! - without faults: every message arrives once, unchanged and in order
//!   (the digest of what each end accepted equals the digest of what was
//!   sent), `sent`/`received` match, nothing is rejected, foreign or lost;
//! - with the same injected faults (1 % dropped, 1 % corrupted frames each
//!   way, fixed seeds): the exchange still completes with the same digest
//!   (nothing corrupted is ever returned), and every corrupted frame is
//!   rejected by its CRC (`rejected_crc` of the receiver equals
//!   `injected_corrupted` of the sender); links with no wire frames
//!   (inproc) refuse fault injection instead.
use std::time::{Duration, Instant};

use amb_signals::{command_flags, sample_flags, CurrentCommand, SensorSample, AXES, COILS};

use crate::faults::TxFaults;
use crate::{CtrlEnd, LinkStats, PlantEnd};

/// FNV-1a over the accepted messages' fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Digest(u64);

impl Digest {
    fn new() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 = (self.0 ^ u64::from(x)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// A message: its tick, its flags and its counts, each little-endian.
    fn message(&mut self, tick: u32, flags: u16, counts: impl IntoIterator<Item = [u8; 2]>) {
        self.bytes(&tick.to_le_bytes());
        self.bytes(&flags.to_le_bytes());
        counts.into_iter().for_each(|c| self.bytes(&c));
    }
    fn sample(&mut self, s: &SensorSample) {
        self.message(s.tick, s.flags, s.adc_counts.map(i16::to_le_bytes));
    }
    fn command(&mut self, c: &CurrentCommand) {
        self.message(c.answers_tick, c.flags, c.coil_counts.map(u16::to_le_bytes));
    }
}

/// Sample k: pseudo-random counts over the whole range, a flag now and then.
fn sample_for(k: u32) -> SensorSample {
    let mut s = k.wrapping_mul(0x9E37_79B9) | 1;
    let mut adc_counts = [0i16; AXES];
    for c in adc_counts.iter_mut() {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        *c = s as i16;
    }
    SensorSample {
        tick: k,
        flags: if k % 7 == 3 { sample_flags::FAULT } else { 0 },
        adc_counts,
    }
}

/// The controller's answer: a function of what it received.
fn command_for(s: &SensorSample) -> CurrentCommand {
    let mut coil_counts = [0u16; COILS];
    for (i, c) in coil_counts.iter_mut().enumerate() {
        *c = (s.adc_counts[i % AXES] as u16).rotate_left(i as u32) & 0x3FFF;
    }
    CurrentCommand {
        answers_tick: s.tick,
        flags: command_flags::ENABLE,
        coil_counts,
    }
}

/// What the plant should accept and the controller should see, by
/// construction.
fn expected(n: u32) -> (Digest, Digest) {
    let (mut at_plant, mut at_ctrl) = (Digest::new(), Digest::new());
    for k in 0..n {
        let s = sample_for(k);
        at_ctrl.sample(&s);
        at_plant.command(&command_for(&s));
    }
    (at_plant, at_ctrl)
}

/// What one exchange gave.
#[derive(Debug)]
struct Outcome {
    /// Digest of the commands the plant accepted for each tick (once).
    at_plant: Digest,
    /// Digest of the samples the controller accepted (each tick once).
    at_ctrl: Digest,
    /// Samples sent again because no answer came.
    resent: u64,
    /// Answers for an earlier tick read after it was answered.
    stale: u64,
    plant: LinkStats,
    ctrl: LinkStats,
}

/// The lockstep exchange of `n` samples; `wait` is how long the plant
/// waits for an answer before it resends.
fn exchange<P: PlantEnd + ?Sized, C: CtrlEnd + ?Sized>(
    plant: &mut P,
    ctrl: &mut C,
    n: u32,
    wait: Duration,
) -> Outcome {
    let (mut at_plant, mut at_ctrl) = (Digest::new(), Digest::new());
    let (mut resent, mut stale) = (0u64, 0u64);
    let mut seen_by_ctrl: Option<u32> = None;
    let give_up = Instant::now() + Duration::from_secs(120);
    for k in 0..n {
        let s = sample_for(k);
        let mut first = true;
        'answer: loop {
            assert!(Instant::now() < give_up, "tick {k}: the exchange stalled");
            if !first {
                resent += 1;
            }
            first = false;
            plant.send(&s).unwrap();
            // The controller answers whatever it gets (a resent sample too).
            let deadline = Instant::now() + wait;
            while let Some(got) = ctrl.recv_until(deadline).unwrap() {
                assert!(got.tick <= k, "a sample from the future: {got:?}");
                if seen_by_ctrl.is_none_or(|t| got.tick > t) {
                    assert_eq!(got, sample_for(got.tick), "changed on the way");
                    at_ctrl.sample(&got);
                    seen_by_ctrl = Some(got.tick);
                }
                ctrl.send(&command_for(&got)).unwrap();
                if got.tick == k {
                    break;
                }
            }
            let deadline = Instant::now() + wait;
            while let Some(c) = plant.recv_until(deadline).unwrap() {
                if c.answers_tick == k {
                    assert_eq!(c, command_for(&s), "changed on the way");
                    at_plant.command(&c);
                    break 'answer;
                }
                assert!(c.answers_tick < k, "an answer from the future: {c:?}");
                stale += 1;
            }
        }
    }
    Outcome {
        at_plant,
        at_ctrl,
        resent,
        stale,
        plant: plant.stats(),
        ctrl: ctrl.stats(),
    }
}

/// The suite on one link; `open` gives a fresh connected pair each call.
fn suite<P: PlantEnd, C: CtrlEnd>(
    name: &str,
    mut open: impl FnMut() -> (P, C),
    n: u32,
    wait: Duration,
) {
    let (plant_expected, ctrl_expected) = expected(n);

    // Clean: every message once, unchanged, in order; counters agree.
    let (mut plant, mut ctrl) = open();
    let o = exchange(&mut plant, &mut ctrl, n, wait);
    eprintln!("{name} clean: {o:?}");
    assert_eq!(o.at_ctrl, ctrl_expected, "{name}: samples");
    assert_eq!(o.at_plant, plant_expected, "{name}: commands");
    assert_eq!((o.resent, o.stale), (0, 0), "{name}");
    for (who, st) in [("plant", o.plant), ("ctrl", o.ctrl)] {
        assert_eq!(st.sent, u64::from(n), "{name} {who}: {st:?}");
        assert_eq!(st.received, u64::from(n), "{name} {who}: {st:?}");
        assert_eq!(st.rejected(), 0, "{name} {who}: {st:?}");
        assert_eq!(st.foreign_ignored, 0, "{name} {who}: {st:?}");
        assert_eq!(st.overflow_dropped, 0, "{name} {who}: {st:?}");
    }
    drop((plant, ctrl));

    // The same injected faults on every link with wire frames.
    let (mut plant, mut ctrl) = open();
    let faults = |seed| TxFaults::new(0.01, 0.01, seed).unwrap();
    let refused = plant.set_tx_faults(faults(1)).is_err();
    assert_eq!(
        refused,
        ctrl.set_tx_faults(faults(2)).is_err(),
        "{name}: both ends take faults, or neither"
    );
    if refused {
        assert_eq!(
            name, "inproc",
            "only a link without wire frames refuses faults"
        );
        return;
    }
    let o = exchange(&mut plant, &mut ctrl, n, wait);
    eprintln!("{name} faults: {o:?}");
    assert_eq!(o.at_ctrl, ctrl_expected, "{name}: samples under faults");
    assert_eq!(o.at_plant, plant_expected, "{name}: commands under faults");
    assert!(
        o.plant.injected_dropped + o.plant.injected_corrupted > 0,
        "{name}: {o:?}"
    );
    assert!(
        o.ctrl.injected_dropped + o.ctrl.injected_corrupted > 0,
        "{name}: {o:?}"
    );
    assert_eq!(
        o.ctrl.rejected_crc, o.plant.injected_corrupted,
        "{name}: {o:?}"
    );
    assert_eq!(
        o.plant.rejected_crc, o.ctrl.injected_corrupted,
        "{name}: {o:?}"
    );
    assert!(o.resent > 0, "{name}: faults cost resends: {o:?}");
}

#[test]
fn inproc() {
    suite(
        "inproc",
        || crate::inproc::pair(64),
        2000,
        Duration::from_millis(50),
    );
}

/// The serial link (the firmware's UART) over a Unix socket pair, as QEMU
/// carries it.
#[test]
fn serial() {
    use crate::serial::{SerialCtrlEnd, SerialPlantEnd};
    suite(
        "serial",
        || {
            let (a, b) = std::os::unix::net::UnixStream::pair().unwrap();
            (
                SerialPlantEnd::new(a, "plant").unwrap(),
                SerialCtrlEnd::new(b, "ctrl").unwrap(),
            )
        },
        2000,
        Duration::from_millis(50),
    );
}

#[cfg(feature = "iceoryx2")]
#[test]
fn iceoryx2() {
    use crate::iox::{IoxCtrlEnd, IoxPlantEnd, IoxSettings};
    let mut run = 0;
    suite(
        "iceoryx2",
        || {
            run += 1;
            let s = IoxSettings {
                instance: format!("conf-{}-{run}", std::process::id()),
                ..Default::default()
            };
            (
                IoxPlantEnd::plant(&s).unwrap(),
                IoxCtrlEnd::ctrl(&s).unwrap(),
            )
        },
        2000,
        Duration::from_millis(50),
    );
}

#[cfg(feature = "can")]
fn can(fd: bool) {
    use amb_signals::can::CanLayout;
    let iface = std::env::var("AMB_CAN_IFACE").unwrap_or_else(|_| "vcan0".into());
    if let Err(e) = crate::can::check_interface(&iface, fd) {
        eprintln!("SKIPPED (needs {iface}: run inside hil/vcan-guest): {e}");
        return;
    }
    let layout = CanLayout::preset(fd);
    suite(
        if fd { "can-fd" } else { "can" },
        || {
            (
                crate::can::open_plant(&iface, &layout).unwrap(),
                crate::can::open_ctrl(&iface, &layout).unwrap(),
            )
        },
        400,
        Duration::from_millis(200),
    );
}

#[cfg(feature = "can")]
#[test]
fn can_classic() {
    can(false);
}

#[cfg(feature = "can")]
#[test]
fn can_fd() {
    can(true);
}
