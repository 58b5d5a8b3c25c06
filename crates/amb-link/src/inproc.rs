//! In-process link over crossbeam bounded channels: for `amb sim`, tests and
//! benchmarks. Both ends live in one process (usually two threads).
use crossbeam::channel::{bounded, Receiver, Sender, TryRecvError, TrySendError};

use crate::{Endpoint, LinkError, LinkStats};

/// One end of an in-process link.
pub struct InprocEnd<Tx, Rx> {
    tx: Sender<Tx>,
    rx: Receiver<Rx>,
    stats: LinkStats,
}

crate::end_aliases!(InprocEnd: InprocPlantEnd, InprocCtrlEnd);

/// Creates a connected pair `(plant_end, ctrl_end)`; each direction buffers
/// `capacity` messages (at least 1). A send into a full buffer drops the
/// message and counts it in `overflow_dropped`.
pub fn pair(capacity: usize) -> (InprocPlantEnd, InprocCtrlEnd) {
    let (s_tx, s_rx) = bounded(capacity.max(1));
    let (c_tx, c_rx) = bounded(capacity.max(1));
    (
        InprocEnd {
            tx: s_tx,
            rx: c_rx,
            stats: LinkStats::default(),
        },
        InprocEnd {
            tx: c_tx,
            rx: s_rx,
            stats: LinkStats::default(),
        },
    )
}

impl<Tx: Copy, Rx: Copy> Endpoint for InprocEnd<Tx, Rx> {
    type Tx = Tx;
    type Rx = Rx;

    fn send(&mut self, msg: &Tx) -> Result<(), LinkError> {
        match self.tx.try_send(*msg) {
            Ok(()) => {
                self.stats.sent += 1;
                Ok(())
            }
            Err(TrySendError::Full(_)) => {
                self.stats.overflow_dropped += 1;
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => {
                Err(LinkError::Send("in-process peer has gone".into()))
            }
        }
    }

    fn try_recv(&mut self) -> Result<Option<Rx>, LinkError> {
        match self.rx.try_recv() {
            Ok(m) => {
                self.stats.received += 1;
                Ok(Some(m))
            }
            Err(TryRecvError::Empty) => Ok(None),
            // A peer that finished cleanly may drop its end after its last
            // message; report "nothing" and let the caller's timeout decide.
            Err(TryRecvError::Disconnected) => Ok(None),
        }
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }

    fn name(&self) -> &'static str {
        "inproc"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use amb_signals::SensorSample;

    #[test]
    fn delivers_in_order_and_counts_overflow() {
        let (mut p, mut c) = pair(4);
        for t in 0..6u32 {
            p.send(&SensorSample {
                tick: t,
                ..Default::default()
            })
            .unwrap();
        }
        assert_eq!(p.stats().sent, 4);
        assert_eq!(p.stats().overflow_dropped, 2);
        for t in 0..4u32 {
            assert_eq!(c.try_recv().unwrap().unwrap().tick, t);
        }
        assert!(c.try_recv().unwrap().is_none());
        assert_eq!(c.stats().received, 4);
    }
}
