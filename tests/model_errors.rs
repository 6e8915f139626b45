//! Identification that survives the model's errors: k, B and the external torque
//! against an error in the model's inertias (0, 1, 5 and 10 %, uniform and per mass)
//! and against an unmodelled ripple harmonic, at the `lab` preset, through the whole
//! pipeline (phase 1, phase 2's phasor fit at 2, 4 and 6 rad/s, Kalman on its chain).
//!
//! Everything else in the model is exact (written down, not taken from the truth):
//! the true torque constant as the nominal, the basis with every effect the plant has
//! and its Coulomb velocity scale, so each case isolates one error. Phase 2 fits the
//! total inertia with k and B, so an inertia error of the model leaves k alone: the
//! fitted values do not depend on the given ΣJ, and what is left is the inertias'
//! shape. Measured (this test prints the table): k within 0.5 % for every inertia case
//! (0.2 % with the exact model), ΣJ within 0.03 %, Kalman external torque 1.8-2.4 %,
//! paper chain 15.7-16.1 % (its differentiators' lag); with the 12th ripple left out of
//! the basis k is 0.14 % off and the Kalman estimate 1.8 %. The rigid-band B is 2-10×
//! off in every case (sometimes significant by its standard error, so used; the Kalman
//! figure of 2.4 % is those cases). Held at the model's ΣJ instead, the same fit is
//! 24 % off at 1 % and 118 % at 5 % (crates/estimators, `stiffness_identification`
//! module docs). The bounds below are within 2× of the worst case; no run may fail.

use flexsense::scenario::{self, convert};
use flexsense::simulated::{self, Outcome};

const TRUE_J: [f64; 3] = [5.1529e-4, 5.1529e-4, 6.1927e-4];

/// |k error|: inside the issue's goal of 1 % and within 2× of the measured worst, 0.49 %.
const K_BOUND: f64 = 0.0095;
/// |ΣJ error| (measured worst: 0.029 %).
const TOTAL_BOUND: f64 = 0.00055;
/// |B error| of the rigid band, which sees B at a thousandth of the signal (measured
/// worst: 965 %): pinned so that it does not get worse unnoticed.
const B_BOUND: f64 = 15.0;
/// Kalman external-torque NRMSE (measured worst: 2.43 %).
const KALMAN_BOUND: f64 = 0.045;
/// Paper-chain external-torque NRMSE at g_d = 80 rad/s (measured worst: 16.1 %, its lag).
const PAPER_BOUND: f64 = 0.3;

fn scenario(model_j: [f64; 3], basis: &str) -> String {
    let list = |v: &[f64]| {
        format!(
            "[{}]",
            v.iter()
                .map(|x| format!("{x:e}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    format!(
        r#"[scenario]
name = "model_errors"
seed = 5

[plant.actuator]
inertia_kgm2 = 2.4035e-5
pole_pairs = 4
ripple = [{{ order = 6, cos = 0.02, sin = -0.012 }}, {{ order = 12, cos = 0.006, sin = 0.004 }}]
viscous_friction_nms_per_rad = 2e-5
coulomb_friction_nm = 1e-4
coulomb_velocity_scale_rad_per_s = 0.1

[plant.chain]
inertias_kgm2 = {}
stiffness_nm_per_rad = 1.5465
damping_nms_per_rad = 8.433e-4

[plant.sensors]
preset = "lab"

[model.actuator]
inertia_kgm2 = 2.09e-5
torque_constant_nm_per_a = 0.0406
basis = {basis}
coulomb_velocity_scale_rad_per_s = 0.1

[model.chain]
inertias_kgm2 = {}
stiffness_nm_per_rad = 1.45
damping_nms_per_rad = 1e-3

[model.sensors]
preset = "lab"

[identification.actuator]
duration_s = 12.0
input = {{ kind = "sum_of_sines", components = [
    {{ amplitude = 0.03, frequency_rad_per_s = 0.7 }},
    {{ amplitude = 0.08, frequency_rad_per_s = 13.0 }},
    {{ amplitude = 0.05, frequency_rad_per_s = 37.0 }},
    {{ amplitude = 0.04, frequency_rad_per_s = 83.0 }},
] }}

[identification.chain]
duration_s = 60.0
fit = "phasor"
input = {{ kind = "shaped", shaper = "zvd", signal = {{ kind = "sum_of_sines", components = [
    {{ amplitude = 0.6, frequency_rad_per_s = 2.0 }},
    {{ amplitude = 0.6, frequency_rad_per_s = 4.0 }},
    {{ amplitude = 0.6, frequency_rad_per_s = 6.0 }},
] }} }}

[run]
duration_s = 10.0
settle_s = 2.0
input = {{ kind = "shaped", shaper = "zvd", signal = {{ kind = "sine", amplitude = 0.1, frequency_rad_per_s = 1.3 }} }}

[[run.external_torques]]
mass = 3
signal = {{ kind = "sine", amplitude = 0.02, frequency_rad_per_s = 2.0 }}

[estimators]
bandwidth_rad_per_s = 300.0
differentiator = {{ kind = "filtered", bandwidth_rad_per_s = 80.0 }}
methods = ["paper", "rigid", "kalman"]
"#,
        list(&TRUE_J),
        list(&model_j),
    )
}

const FULL_BASIS: &str =
    r#"["current", "velocity", "acceleration", "coulomb", "ripple:6", "ripple:12"]"#;

fn run(text: &str) -> Outcome {
    let s = scenario::parse(
        std::path::Path::new("model_errors.toml"),
        text.as_bytes().to_vec(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
    simulated::execute(&plan, &mut |_, _| {}).unwrap_or_else(|e| panic!("the run failed: {e:#}"))
}

/// (k error, B error, ΣJ error, Kalman and paper-chain external-torque NRMSE) of a run,
/// signed relative errors.
fn figures(o: &Outcome) -> (f64, f64, f64, f64, f64) {
    let rel = |name: &str| {
        let p = o
            .parameters
            .iter()
            .find(|p| p.name == name && p.method == "corrected")
            .unwrap_or_else(|| panic!("no {name}"));
        p.estimate / p.truth.unwrap() - 1.0
    };
    let torque = |m: &str| {
        o.signals
            .iter()
            .find(|s| s.name == "external_torque" && s.method == m)
            .and_then(|s| s.nrmse)
            .unwrap_or_else(|| panic!("{m} external torque"))
    };
    (
        rel("stiffness"),
        rel("damping"),
        rel("total_inertia"),
        torque("kalman"),
        torque("paper"),
    )
}

#[test]
fn k_survives_inertia_errors_up_to_ten_percent_and_an_unmodelled_ripple() {
    let mut cases: Vec<(String, [f64; 3], &str)> = Vec::new();
    for e in [0.0, 0.01, 0.05, 0.10] {
        cases.push((
            format!("uniform {:+.0} %", 100.0 * e),
            TRUE_J.map(|j| j * (1.0 + e)),
            FULL_BASIS,
        ));
        if e > 0.0 {
            let signs = [1.0, -1.0, 1.0];
            let mut j = TRUE_J;
            for i in 0..3 {
                j[i] *= 1.0 + signs[i] * e;
            }
            cases.push((format!("per mass ±{:.0} %", 100.0 * e), j, FULL_BASIS));
        }
    }
    cases.push((
        "12th ripple not in the basis".into(),
        TRUE_J,
        r#"["current", "velocity", "acceleration", "coulomb", "ripple:6"]"#,
    ));
    println!(
        "{:<30} {:>9} {:>10} {:>9} {:>10} {:>10}",
        "case", "k", "B", "ΣJ", "Kalman", "paper"
    );
    for (name, j, basis) in &cases {
        let o = run(&scenario(*j, basis));
        let (k, b, total, kalman, paper) = figures(&o);
        println!(
            "{name:<30} {:>+8.3}% {:>+9.1}% {:>+8.3}% {:>9.2}% {:>9.2}%",
            100.0 * k,
            100.0 * b,
            100.0 * total,
            100.0 * kalman,
            100.0 * paper
        );
        assert!(k.abs() < K_BOUND, "{name}: k {k}");
        assert!(total.abs() < TOTAL_BOUND, "{name}: ΣJ {total}");
        assert!(b.abs() < B_BOUND, "{name}: B {b}");
        assert!(kalman < KALMAN_BOUND, "{name}: Kalman {kalman}");
        assert!(paper < PAPER_BOUND, "{name}: paper {paper}");
    }
}
