//! What the pulse check expects: the held-currents excursion that bounds
//! a pulse, and the linearised closed loop's response to it.
use amb_control::Controller;
use amb_plant::force::MagnetAxis;
use amb_plant::RigParams;
use amb_signals::AXES;

use crate::BoardError;

/// Rigid-rotor prediction of a pulse: the displacement at the sensor of
/// `axis` after `t_s` of `di_a` (differential, A) on that axis with every
/// other current held: `m q'' = ks x + ki di` at the AMB planes (the
/// magnets' negative stiffness `ks` and current gain `ki` at the bias),
/// integrated with a 1 us step. Returns (um, ki N/A, ks N/m).
pub(crate) fn predict_um(
    rig: &RigParams,
    ctrl: &Controller,
    axis: usize,
    di_a: f64,
    t_s: f64,
) -> (f64, f64, f64) {
    let p = ctrl.params();
    let dt = 1e-6;
    let steps = (t_s / dt).round() as usize;
    // The amplifiers follow the reference with a first-order lag.
    let tau_s = 1.0 / (2.0 * std::f64::consts::PI * rig.amplifier.cutoff_hz);
    let di_at = |i: usize| di_a * (1.0 - (-(i as f64 * dt) / tau_s).exp());
    if axis == 4 {
        let a = &rig.axial_amb;
        let m = MagnetAxis::new(a.air_gap_m, a.pole_area_m2, a.turns_per_coil, 0.0);
        let i0 = p.axes[4].bias_current_a;
        let (ki, ks) = (m.ki_n_per_a(i0), m.ks_n_per_m(i0));
        let (mut x, mut v) = (0.0f64, 0.0f64);
        for i in 0..steps {
            let acc = (ks * x + ki * di_at(i)) / rig.rotor.mass_kg;
            v += acc * dt;
            x += v * dt;
        }
        return (x * 1e6, ki, ks);
    }
    // Radial plane: translation x of the centre of mass and tilt b.
    let zc = rig.rotor.center_of_mass_z_m;
    let l_amb = [rig.radial_amb[0].z_m - zc, rig.radial_amb[1].z_m - zc];
    let l_sen = [rig.sensors.plane_z_m[0] - zc, rig.sensors.plane_z_m[1] - zc];
    let j = axis / 2; // AMB / sensor plane of the axis
    let mag: [(f64, f64); 2] = core::array::from_fn(|b| {
        let a = &rig.radial_amb[b];
        let m = MagnetAxis::new(
            a.air_gap_m,
            a.pole_area_m2,
            a.turns_per_coil,
            a.pole_angle_deg,
        );
        let i0 = p.axes[2 * b + axis % 2].bias_current_a;
        (m.ki_n_per_a(i0), m.ks_n_per_m(i0))
    });
    let (mass, inertia) = (rig.rotor.mass_kg, rig.rotor.transverse_inertia_kg_m2);
    let (mut x, mut b, mut vx, mut vb) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..steps {
        let mut f = 0.0;
        let mut tq = 0.0;
        for k in 0..2 {
            let xa = x + b * l_amb[k];
            let fk = mag[k].1 * xa + if k == j { mag[k].0 * di_at(i) } else { 0.0 };
            f += fk;
            tq += fk * l_amb[k];
        }
        vx += f / mass * dt;
        vb += tq / inertia * dt;
        x += vx * dt;
        b += vb * dt;
    }
    ((x + b * l_sen[j]) * 1e6, mag[j].0, mag[j].1)
}

/// The displacement of `axis` at sample `at_sample`, um, that the
/// linearised closed loop predicts when `di_a` is added to that axis'
/// control current in the commands answering samples `1..=pulse_n` (sample
/// 0 the last one before): the rig's plant linearised about the levitated,
/// centred rotor and discretised exactly for the zero-order hold
/// ([`amb_hil::sens::model`], the model `amb sensitivity` checks against
/// the real loop), with one period of command delay, closed by the very
/// controller code the pulse runs with (no quantisation). The loop stays
/// closed during the pulse, so a lightly damped loop's ringing is in the
/// prediction too.
pub(crate) fn predict_closed_loop_um(
    rig: &RigParams,
    params: &amb_control::ControllerParams,
    axis: usize,
    di_a: f64,
    pulse_n: u64,
    at_sample: u64,
) -> Result<f64, BoardError> {
    let model = amb_hil::sens::model(rig, params).map_err(|e| {
        BoardError::bad_input(format!(
            "pulse check: no linearised closed-loop model to predict from: {e}"
        ))
    })?;
    let mut cp = *params;
    cp.start = amb_control::StartMode::Run;
    let mut ctrl = Controller::new(&cp).map_err(|e| BoardError::bad_input(e.to_string()))?;
    let zero = [0.0; AXES];
    for _ in 0..10 {
        ctrl.step_m(&zero, false);
    }
    let n = model.phi.nrows();
    let mut x = nalgebra::DVector::<f64>::zeros(n);
    let mut u_prev = nalgebra::DVector::<f64>::zeros(AXES);
    let mut y_at = 0.0;
    for j in 0..=at_sample {
        let y = &model.c * &x;
        if j == at_sample {
            y_at = y[axis];
            break;
        }
        let ym: [f64; AXES] = core::array::from_fn(|k| y[k]);
        let (coils, _) = ctrl.step_m(&ym, false);
        let mut u =
            nalgebra::DVector::<f64>::from_fn(AXES, |k, _| 0.5 * (coils[2 * k] - coils[2 * k + 1]));
        if (1..=pulse_n).contains(&j) {
            u[axis] += di_a;
        }
        // The command answering sample j acts over [t_{j+1}, t_{j+2}).
        x = &model.phi * &x + &model.gamma * &u_prev;
        u_prev = u;
    }
    Ok(y_at * 1e6)
}
