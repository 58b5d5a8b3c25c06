//! The firmware's work, on any hardware with a [`PlantLink`] and a
//! [`StepTimer`]: take the controller's parameters, then answer every
//! sensor sample with a current command, as the host's controller loop
//! does (`amb_hil::ctrl_loop`): a repeated sample gets the command already
//! computed, an END sample is answered and ends the run.
use amb_control::{Controller, ControllerParams};
use amb_signals::can::{CanLayout, Decoded, Decoder, Encoder};
use amb_signals::serial::{params_status, StepStats, MAX_PACKET};
use amb_signals::{sample_flags, CurrentCommand, SensorSample};

use crate::hw::{Incoming, PlantLink, StepTimer};

/// The frames on the wire: the CAN FD layout (one 16-byte frame per sample,
/// one 24-byte frame per command), E2E-protected as on the bus.
pub const LAYOUT: CanLayout = CanLayout::FD;

/// A run in progress: the controller and the protocol's state.
struct Run {
    ctrl: Controller<f32>,
    enc: Encoder<CurrentCommand>,
    dec: Decoder<SensorSample>,
    last_tick: Option<u32>,
    last_cmd: CurrentCommand,
    stats: StepStats,
}

/// What the firmware measured of its core at boot (`main`).
#[derive(Clone, Copy, Debug, Default)]
pub struct BootFigures {
    /// Timer counts of the calibration loop.
    pub calib_ticks: u32,
}

/// The firmware: waiting for parameters, or in a run.
pub struct Firmware<L: PlantLink, T: StepTimer> {
    link: L,
    timer: T,
    boot: BootFigures,
    /// The deepest stack so far, read when a run ends.
    stack_peak: fn() -> u32,
    run: Option<Run>,
}

impl<L: PlantLink, T: StepTimer> Firmware<L, T> {
    /// The firmware on `link` and `timer`, waiting for its parameters;
    /// `stack_peak` reads the stack's high-water mark, bytes.
    pub fn new(link: L, timer: T, boot: BootFigures, stack_peak: fn() -> u32) -> Self {
        Self {
            link,
            timer,
            boot,
            stack_peak,
            run: None,
        }
    }

    /// The link (to clear its interrupt between drains).
    pub fn link(&mut self) -> &mut L {
        &mut self.link
    }

    /// Takes everything the link has received and acts on it.
    pub fn poll(&mut self) {
        let mut buf = [0u8; MAX_PACKET];
        while let Some(item) = self.link.next(&mut buf) {
            match item {
                Incoming::Params(blob) => self.start(blob),
                Incoming::Frame(id, data) => {
                    let t_rx = self.timer.now();
                    let Some(run) = self.run.as_mut() else {
                        continue;
                    };
                    if let Decoded::Message(s) = run.dec.feed(id, data, true) {
                        self.on_sample(&s, t_rx);
                    }
                }
            }
        }
    }

    /// A parameter download: build the single-precision controller, answer
    /// with the status, and on success say READY.
    fn start(&mut self, blob: &[u8]) {
        let status = match postcard::from_bytes::<ControllerParams>(blob) {
            Err(_) => params_status::UNDECODABLE,
            Ok(p) => match Controller::<f32>::build(&p) {
                Err(_) => params_status::REFUSED,
                Ok(ctrl) => {
                    self.run = Some(Run {
                        ctrl,
                        enc: Encoder::new(&LAYOUT).expect("the FD preset is valid"),
                        dec: Decoder::new(&LAYOUT).expect("the FD preset is valid"),
                        last_tick: None,
                        last_cmd: CurrentCommand::ready(),
                        stats: StepStats {
                            step_ticks_min: u32::MAX,
                            calib_ticks: self.boot.calib_ticks,
                            ..StepStats::default()
                        },
                    });
                    params_status::OK
                }
            },
        };
        self.link.answer_params(status);
        if status == params_status::OK {
            self.send_command(&CurrentCommand::ready(), None);
        }
    }

    /// A sample, whose frame arrived at timer count `t_rx`.
    fn on_sample(&mut self, s: &SensorSample, t_rx: u32) {
        let known = sample_flags::END | sample_flags::FAULT | sample_flags::AMP_OFF;
        let Some(run) = self.run.as_mut() else {
            return;
        };
        if s.flags & !known != 0 {
            return;
        }
        if let Some(t) = run.last_tick {
            if s.tick == t {
                // The plant did not get the answer: the same command again
                // (a repeated END is not answered twice).
                if s.flags & sample_flags::END == 0 {
                    run.stats.resent += 1;
                    let cmd = run.last_cmd;
                    self.send_command(&cmd, None);
                }
                return;
            }
            if s.tick < t {
                return;
            }
        }
        let t0 = self.timer.now();
        let cmd = run.ctrl.step(s);
        let dt = self.timer.elapsed(t0, self.timer.now());
        let st = &mut run.stats;
        st.steps += 1;
        st.step_ticks_total += dt as u64;
        st.step_ticks_max = st.step_ticks_max.max(dt);
        st.step_ticks_min = st.step_ticks_min.min(dt);
        run.last_tick = Some(s.tick);
        run.last_cmd = cmd;
        self.send_command(&cmd, Some(t_rx));
        if s.flags & sample_flags::END != 0 {
            self.report();
        }
    }

    /// Encodes and sends `cmd`; with `t_rx` (the timer count at the
    /// sample's arrival) the time from there to the encoded frames is
    /// recorded: frame check, step and frame encode, not the link's own
    /// byte or bus time.
    fn send_command(&mut self, cmd: &CurrentCommand, t_rx: Option<u32>) {
        let Some(run) = self.run.as_mut() else {
            return;
        };
        let g = run.enc.encode(cmd);
        if let Some(t) = t_rx {
            let dt = self.timer.elapsed(t, self.timer.now());
            run.stats.sample_ticks_total += dt as u64;
            run.stats.sample_ticks_max = run.stats.sample_ticks_max.max(dt);
        }
        for f in g.as_slice() {
            self.link.send_frame(f.id, f.payload());
        }
    }

    fn report(&mut self) {
        let Some(run) = self.run.as_ref() else {
            return;
        };
        let d = run.dec.stats();
        let mut st = run.stats;
        st.state = run.ctrl.state().code();
        st.stack_peak_bytes = (self.stack_peak)();
        st.malformed = self.link.malformed();
        st.rejected = d.rejected().min(u32::MAX as u64) as u32;
        self.link.report(&st);
    }
}
