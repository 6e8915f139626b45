//! End-to-end: full-band stiffness and damping identification (docs/DESIGN.md §3
//! "Beyond the paper") by a driving-point impedance fit at multisine lines, at
//! the `lab` sensor preset, with the actuator identified on an unloaded record.
//!
//! The multisine comes from `ExcitationDesign`, built from a first guess off
//! by +15 % in k and ×2 in B (so the lines through the resonances are placed
//! from the guess, not the truth); 10 s settling, then whole 10 s periods.
//!
//! Pins:
//! - Table I chain (`B = 8.433e-4`), uniform fit: k within 0.2 %, B within 2 %;
//! - a 5-mass chain with non-uniform inertias and per-link stiffness and
//!   damping, per-link fit: every k_i within 0.2 %, every B_i within 2 %.
//!
//! Each on 8 noise seeds. Measured (worst |error| over the seeds): Table I
//! k 0.013 %, B 0.32 %; 5 masses k_1 0.074 %, B_4 1.0 %. Before the phasors were
//! taken of differenced signals (`fullband_identification::DIFFERENCES`), the
//! motor's creeping drift leaked onto the lines and k_1 of the 5-mass chain
//! came out -6.7 %.

mod common_beyond;

use common_beyond::*;
use flexsense_estimators::actuator_identification::ActuatorReport;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::fullband_identification::{
    ExcitationDesign, FullbandIdentification, Parameterization, chain_resonances,
};
use flexsense_estimators::reflected_torque_observer::ReflectedTorqueObserver;
use flexsense_estimators::stiffness_identification::RigidRecord;
use flexsense_sim::signal::Sine;
use flexsense_sim::{Chain, Link, Signal};

const PERIOD: f64 = 10.0;
const SETTLE: f64 = 10.0;

fn fit(
    report: &ActuatorReport,
    truth: &Chain,
    parameterization: Parameterization,
    periods: usize,
    seed: u64,
) -> flexsense_estimators::fullband_identification::FullbandReport {
    let guess = ChainParameters {
        inertias: truth.inertias.clone(),
        stiffness: truth.links.iter().map(|l| 1.15 * l.stiffness).collect(),
        damping: truth.links.iter().map(|l| 2.0 * l.damping).collect(),
    };
    // Lines through the free-motor modes only: at the clamped-motor modes the
    // motor barely moves and the impedance ratio is encoder noise.
    let (free, _clamped) = chain_resonances(report.rotor_inertia(), &guess);
    let mut design = ExcitationDesign::new(DT, PERIOD, free, 0.5);
    design.resonance_span = 0.2;
    design.lines_per_resonance = 15;
    let exc = design.design().expect("excitation design");
    let input = Signal::SumOfSines(
        exc.lines
            .iter()
            .zip(&exc.phases)
            .map(|(&frequency, &phase)| Sine {
                amplitude: exc.amplitude,
                frequency,
                phase,
            })
            .collect(),
    );
    let rec = run(
        lab_config(truth.clone(), input, seed),
        SETTLE + periods as f64 * PERIOD + 0.01,
    );
    let mut obs = ReflectedTorqueObserver::new(observer(100.0), report).unwrap();
    let record = RigidRecord::from_measurements(&mut obs, &measured(&rec));
    let r = FullbandIdentification::new(DT, guess, &exc, SETTLE)
        .parameterization(parameterization)
        .identify(&record)
        .expect("full-band fit");
    println!(
        "{} lines from {:.2} to {:.1} rad/s, amplitude {:.4} A per line (peak 0.5 A)",
        exc.lines.len(),
        exc.lines[0],
        exc.lines.last().unwrap(),
        exc.amplitude
    );
    r
}

fn check(r: &flexsense_estimators::fullband_identification::FullbandReport, truth: &Chain) {
    print!("{r}");
    let mut worst: Vec<(f64, f64, f64)> = r
        .lines
        .iter()
        .zip(&r.model)
        .map(|(l, z)| (l.frequency, (z / l.impedance()).ln().norm(), l.log_std))
        .collect();
    worst.sort_by(|a, b| b.1.total_cmp(&a.1));
    println!(
        "  worst lines (rad/s, |ln Z_model/Z_meas|, noise): {:.3?}",
        &worst[..6]
    );
    for (i, l) in truth.links.iter().enumerate() {
        let ek = r.stiffness[i] / l.stiffness - 1.0;
        let eb = r.damping[i] / l.damping - 1.0;
        println!(
            "  link {}: k error {:+.4} % ({:.1} SE), B error {:+.3} % ({:.1} SE)",
            i + 1,
            100.0 * ek,
            (r.stiffness[i] - l.stiffness) / r.stiffness_se[i],
            100.0 * eb,
            (r.damping[i] - l.damping) / r.damping_se[i]
        );
        assert!(ek.abs() <= 2e-3, "link {} k error {ek}", i + 1);
        assert!(eb.abs() <= 2e-2, "link {} B error {eb}", i + 1);
    }
}

#[test]
fn fullband_fit_of_the_table1_chain_at_the_lab_preset() {
    let report = identify_actuator();
    let truth = Chain::paper_table1(8.433e-4);
    for seed in 51..59 {
        let r = fit(&report, &truth, Parameterization::Uniform, 5, seed);
        check(&r, &truth);
    }
}

#[test]
fn fullband_per_link_fit_of_a_five_mass_non_uniform_chain() {
    let report = identify_actuator();
    let stiffness = [3.0, 2.0, 2.5, 1.5, 1.0];
    let damping = [1.5e-3, 1.0e-3, 1.2e-3, 8e-4, 5e-4];
    let truth = Chain {
        inertias: vec![2e-4, 4e-4, 3e-4, 5e-4, 2.5e-4],
        links: stiffness
            .iter()
            .zip(&damping)
            .map(|(&stiffness, &damping)| Link { stiffness, damping })
            .collect(),
        ..Default::default()
    };
    for seed in 52..60 {
        let r = fit(&report, &truth, Parameterization::PerLink, 5, seed);
        check(&r, &truth);
    }
}
