//! Shared plant for the `beyond_*` end-to-end tests: the true actuator of
//! `tests/common/plant.rs` (inertia +15 %, 6th/12th ripple, viscous and
//! Coulomb friction; reused read-only) at the `lab` sensor preset: 16-bit
//! encoder (floor), 1 kHz, backward-difference velocity, 5 mA current noise,
//! 12-bit current ADC over ±5 A.
// Each test file uses a different subset of the helpers.
#![allow(dead_code, unused_imports)]

#[path = "../common/plant.rs"]
pub mod plant;

use flexsense_estimators::actuator_identification::{
    ActuatorIdentification, ActuatorReport, Anchor,
};
use flexsense_estimators::disturbance_observer::ObserverConfig;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_sim::{Chain, Sensors, Signal, SimConfig, Substeps, Timing, VelocityMeasurement};

/// `lab` control period, s.
pub const DT: f64 = 1e-3;

/// The `lab` sensor preset with the given noise seed.
pub fn lab_sensors(seed: u64) -> Sensors {
    Sensors {
        encoder_counts_per_rev: Some(65536),
        velocity: VelocityMeasurement::BackwardDifference,
        current_noise_std: 5e-3,
        current_offset: 0.0,
        current_adc_bits: Some(12),
        current_adc_range: 5.0,
        seed,
        encoder_dof: 0,
    }
}

/// A `lab` configuration: the given chain and current, the true actuator of `plant`.
pub fn lab_config(chain: Chain, input: Signal, seed: u64) -> SimConfig {
    let mut c = SimConfig::new(chain, input);
    c.actuator = plant::actuator(1.0);
    c.sensors = lab_sensors(seed);
    c.timing = Timing {
        sample_period: DT,
        substeps: Substeps::Auto,
    };
    c
}

pub use plant::{measured, nrmse, run};

/// Observer settings at the `lab` rate: Table I nominal actuator, `Q` bandwidth `g`.
pub fn observer(g: f64) -> ObserverConfig {
    plant::observer_at(g, DT)
}

/// Identify the actuator on a 12 s unloaded `lab` record (anchor: the nominal torque constant).
pub fn identify_actuator() -> ActuatorReport {
    let rec = run(
        lab_config(Chain::default(), plant::unloaded_input(), 11),
        12.0,
    );
    ActuatorIdentification::new(observer(100.0), plant::basis())
        .anchor(Anchor::NominalTorqueConstant)
        .identify(&measured(&rec))
        .expect("identification of the unloaded actuator")
}

/// The paper's Table I chain at damping `damping` (N·m·s/rad), as the estimators'
/// chain parameters (the truth: these tests do not identify the chain).
pub fn table1_chain_parameters(damping: f64) -> ChainParameters {
    let c = Chain::paper_table1(damping);
    ChainParameters {
        inertias: c.inertias.clone(),
        stiffness: c.links.iter().map(|l| l.stiffness).collect(),
        damping: c.links.iter().map(|l| l.damping).collect(),
    }
}
