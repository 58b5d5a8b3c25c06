//! `step` of the plant and of the controller never allocate: counted with a
//! wrapping global allocator over a closed-loop run.
use amb_control::{seed_controller, Controller};
use amb_plant::{seed_rig, FlexParams, Plant, PlantModel, SpinProfile, Unbalance};
use amb_signals::{command_flags, CurrentCommand, COILS};
use amb_testkit::{count_allocations, CountingAlloc, OnePeriodDelay};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn plant_and_controller_steps_do_not_allocate() {
    let rig = seed_rig();
    let plant = Plant::new(&rig).unwrap();
    assert_eq!(steps_allocations(plant, &rig), 0);
}

#[test]
fn fe_plant_steps_do_not_allocate_spinning_on_a_moving_base() {
    let mut rig = seed_rig();
    rig.flexible = Some(FlexParams {
        rotor: amb_rotor::seed_like_rotor(),
        reduction_max_freq_hz: 2000.0,
        unbalance: vec![Unbalance {
            z_m: 0.26,
            mass_eccentricity_kg_m: 1e-5,
            phase_deg: 0.0,
        }],
    });
    rig.substeps = 2;
    rig.spin = SpinProfile {
        start_rpm: 0.0,
        end_rpm: 6000.0,
        ramp_s: 1.0,
    };
    let mut plant = Plant::new(&rig).unwrap();
    let motion = amb_config::load_motion(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/motion/zhang2023-case3-10deg-5s-50mm-1hz.toml"),
    )
    .unwrap();
    plant.set_motion(Some(motion)).unwrap();
    assert_eq!(steps_allocations(plant, &rig), 0);
}

/// Allocations made by 2000 closed-loop steps (plant, controller, observation).
fn steps_allocations(mut plant: Plant, rig: &amb_plant::RigParams) -> u64 {
    let mut ctrl = Controller::new(&seed_controller(rig.period_s(), rig.scaling)).unwrap();
    let mut lp = OnePeriodDelay::new(CurrentCommand {
        answers_tick: u32::MAX,
        flags: command_flags::ENABLE,
        coil_counts: [1300; COILS],
    });
    count_allocations(|| {
        lp.run(&mut plant, &mut ctrl, 2000, |p, _, _| {
            let _ = std::hint::black_box(p.observe());
        })
    })
    .1
}

#[test]
fn the_counter_sees_an_allocation() {
    amb_testkit::assert_counter_counts();
}
