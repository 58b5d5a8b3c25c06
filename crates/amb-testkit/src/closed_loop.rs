//! Plant and controller in one thread with the one-period command delay.
use amb_control::{ControllerOf, ControllerParams, Real};
use amb_plant::PlantModel;
use amb_signals::{command_flags, CurrentCommand, SensorSample, AXES, COILS};

/// The one-period-delay loop: at tick k the plant's sensors are read into
/// sample k, the controller answers it, and the plant steps one period
/// with the command answering sample k-1 (the first command at tick 0).
/// The answer to sample k is applied over tick k+1: the timing rule of the
/// plant and controller loops.
#[derive(Clone, Copy, Debug)]
pub struct OnePeriodDelay {
    /// The command the plant applies at the next tick: the controller's
    /// last answer (the first command before tick 0).
    pub pending: CurrentCommand,
    /// The next tick.
    pub tick: u32,
}

/// What one tick of [`OnePeriodDelay`] did.
#[derive(Clone, Copy, Debug)]
pub struct Tick {
    /// The sample the controller answered (flags 0).
    pub sample: SensorSample,
    /// The command the plant stepped with.
    pub applied: CurrentCommand,
    /// The controller's answer to `sample`, applied at the next tick.
    pub answer: CurrentCommand,
}

impl OnePeriodDelay {
    /// A loop at tick 0; the plant applies `first` during it.
    pub fn new(first: CurrentCommand) -> Self {
        Self {
            pending: first,
            tick: 0,
        }
    }

    /// One tick: sample, answer, plant step (see [`OnePeriodDelay`]).
    #[inline]
    pub fn step<P: PlantModel, R: Real>(
        &mut self,
        plant: &mut P,
        ctrl: &mut ControllerOf<R>,
    ) -> Tick {
        let sample = SensorSample {
            tick: self.tick,
            flags: 0,
            adc_counts: plant.read_sensors(),
        };
        let answer = ctrl.step(&sample);
        plant.step(&self.pending);
        let applied = std::mem::replace(&mut self.pending, answer);
        self.tick += 1;
        Tick {
            sample,
            applied,
            answer,
        }
    }

    /// `ticks` ticks; `each(plant, ctrl, tick)` after every one.
    pub fn run<P: PlantModel, R: Real>(
        &mut self,
        plant: &mut P,
        ctrl: &mut ControllerOf<R>,
        ticks: u32,
        mut each: impl FnMut(&mut P, &mut ControllerOf<R>, &Tick),
    ) {
        for _ in 0..ticks {
            let t = self.step(plant, ctrl);
            each(plant, ctrl, &t);
        }
    }
}

/// ENABLE with every coil at its axis' bias current, `answers_tick`
/// `u32::MAX`: what the controller would answer to a centred rotor, the
/// first command of a loop started levitated.
pub fn bias_command(cp: &ControllerParams) -> CurrentCommand {
    CurrentCommand {
        answers_tick: u32::MAX,
        flags: command_flags::ENABLE,
        coil_counts: std::array::from_fn::<_, COILS, _>(|i| {
            cp.scaling.current_to_counts(cp.axes[i / 2].bias_current_a)
        }),
    }
}

const _: () = assert!(COILS == 2 * AXES);
