//! The firmware's work, on any hardware that has a [`SerialPort`] and a
//! [`StepTimer`]: take the controller's parameters, then answer every
//! sensor sample with a current command, as the host's controller loop
//! does (`amb_hil::ctrl_loop`): a repeated sample gets the command already
//! computed, an END sample is answered and ends the run.
use amb_control::{Controller, ControllerParams};
use amb_signals::can::{CanLayout, Decoded, Decoder, Encoder};
use amb_signals::serial::{self, kind, params_status, Deframer, StepStats};
use amb_signals::{sample_flags, CurrentCommand, SensorSample};

use crate::hw::{SerialPort, StepTimer};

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
pub struct Firmware<S: SerialPort, T: StepTimer> {
    port: S,
    timer: T,
    boot: BootFigures,
    /// The deepest stack so far, read when a run ends.
    stack_peak: fn() -> u32,
    deframer: Deframer,
    run: Option<Run>,
    /// Packets of an unknown kind, and frames before any parameters.
    ignored: u32,
}

impl<S: SerialPort, T: StepTimer> Firmware<S, T> {
    /// The firmware on `port` and `timer`, waiting for its parameters;
    /// `stack_peak` reads the stack's high-water mark, bytes.
    pub fn new(port: S, timer: T, boot: BootFigures, stack_peak: fn() -> u32) -> Self {
        Self {
            port,
            timer,
            boot,
            stack_peak,
            deframer: Deframer::new(),
            run: None,
            ignored: 0,
        }
    }

    /// The serial port (to clear its interrupt between drains).
    pub fn port(&mut self) -> &mut S {
        &mut self.port
    }

    /// Reads every byte waiting and acts on each packet completed.
    pub fn poll(&mut self) {
        while let Some(b) = self.port.read() {
            let mut packet = [0u8; serial::MAX_PACKET];
            let n = match self.deframer.push(b) {
                Some(p) => {
                    packet[..p.len()].copy_from_slice(p);
                    p.len()
                }
                None => continue,
            };
            self.on_packet(&packet[..n]);
        }
    }

    fn on_packet(&mut self, p: &[u8]) {
        match p.first() {
            Some(&kind::PARAMS) => self.on_params(&p[1..]),
            Some(&kind::FRAME) => {
                let Some((id, data)) = serial::frame_of(p) else {
                    self.ignored += 1;
                    return;
                };
                let t0 = self.timer.now();
                let Some(run) = self.run.as_mut() else {
                    self.ignored += 1;
                    return;
                };
                if let Decoded::Message(s) = run.dec.feed(id, data, true) {
                    self.on_sample(&s, t0);
                }
            }
            _ => self.ignored += 1,
        }
    }

    /// A parameter download: build the single-precision controller, answer
    /// with the status, and on success say READY.
    fn on_params(&mut self, blob: &[u8]) {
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
        self.send_packet(&[kind::PARAMS_ACK, status]);
        if status == params_status::OK {
            self.send_command(&CurrentCommand::ready(), None);
        }
    }

    /// A sample, whose packet was complete at timer count `t_rx`.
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
            self.send_stats();
        }
    }

    /// Encodes and sends `cmd`; with `t_rx` (the timer count at the
    /// sample's arrival) the time to the encoded packet is recorded.
    fn send_command(&mut self, cmd: &CurrentCommand, t_rx: Option<u32>) {
        let Some(run) = self.run.as_mut() else {
            return;
        };
        let g = run.enc.encode(cmd);
        let mut out = [[0u8; 80]; amb_signals::can::MAX_FRAMES];
        let mut len = [0usize; amb_signals::can::MAX_FRAMES];
        for (k, f) in g.as_slice().iter().enumerate() {
            len[k] = serial::encode_frame(f.id, f.payload(), &mut out[k]);
        }
        if let Some(t) = t_rx {
            let dt = self.timer.elapsed(t, self.timer.now());
            run.stats.sample_ticks_total += dt as u64;
            run.stats.sample_ticks_max = run.stats.sample_ticks_max.max(dt);
        }
        for k in 0..g.len() {
            self.port.write_all(&out[k][..len[k]]);
        }
    }

    fn send_stats(&mut self) {
        let Some(run) = self.run.as_ref() else {
            return;
        };
        let d = run.dec.stats();
        let mut st = run.stats;
        st.state = run.ctrl.state().code();
        st.stack_peak_bytes = (self.stack_peak)();
        st.malformed = self.deframer.stats().malformed.min(u32::MAX as u64) as u32;
        st.rejected =
            (d.rejected_crc + d.rejected_repeated + d.rejected_sequence + d.rejected_length)
                .min(u32::MAX as u64) as u32;
        self.send_packet(&st.to_packet());
    }

    fn send_packet(&mut self, p: &[u8]) {
        let mut out = [0u8; serial::MAX_WIRE];
        if let Some(n) = serial::encode(p, &mut out) {
            self.port.write_all(&out[..n]);
        }
    }
}
