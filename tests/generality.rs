//! Generality: random chains the pipeline was not tuned on, through the whole default
//! pipeline at the `lab` preset, with an honest model.
//!
//! Eight seeded chains, one of each length n = 1..8: inertias and stiffnesses spread
//! over 3× (log-uniform), per-link damping (damping ratio 0.5-2 % at each link's own
//! frequency), the true actuator of the paper scenarios (+15 % rotor inertia, k_t 3 %
//! above the nominal, 6th and 12th ripple, Coulomb friction). The model an engineer
//! would write: CAD inertias 3 % off per mass, the design stiffness ratios 2 % off,
//! a coupling datasheet 6 % soft, the basis without the 12th ripple and with a guessed
//! Coulomb scale, a current-noise figure 20 % below the sensor's; the odd lengths have
//! no damping prior (the fallback damping ratio then serves). The experiments are designed from the model (phase 2's lines at
//! 5, 9 and 13 % of the model's first mode, shapers at the model's modes); the external
//! torque is a sine on the last mass at 4 % of the first mode, unshaped.
//!
//! Every run must complete with a full report (every method's signals, every parameter
//! finite, no NaN metric) and the corrected rigid-band k must be within the bound
//! below: measured over these eight chains, the worst |error| is 5.1 % (the 2.9 %
//! anchor error of the +3 % torque constant included), so the bound is 10 %; the Kalman
//! external torque is worst at n = 8 (6.8 %), bound 10 %.

use flexsense::scenario::{self, convert};
use flexsense::simulated;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The bound on the corrected rigid-band k over the random chains (module docs).
const STIFFNESS_BOUND: f64 = 0.10;
/// The bound on the Kalman external-torque NRMSE over the random chains (module docs).
const KALMAN_BOUND: f64 = 0.10;

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// A random chain of `n` masses and its honest model, as scenario text.
fn scenario_text(n: usize, seed: u64) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let spread = |rng: &mut ChaCha8Rng, base: f64| base * 3f64.powf(rng.random::<f64>());
    let j: Vec<f64> = (0..n).map(|_| spread(&mut rng, 2e-4)).collect();
    let k: Vec<f64> = (0..n).map(|_| spread(&mut rng, 1.0)).collect();
    let b: Vec<f64> = (0..n)
        .map(|i| {
            let zeta = 0.005 + 0.015 * rng.random::<f64>();
            2.0 * zeta * (k[i] * j[i]).sqrt()
        })
        .collect();
    let off = |rng: &mut ChaCha8Rng, x: f64, rel: f64| {
        x * (1.0 + rel * (2.0 * rng.random::<f64>() - 1.0))
    };
    let model_j: Vec<f64> = j.iter().map(|x| off(&mut rng, *x, 0.03)).collect();
    let mut ratios: Vec<f64> = k.iter().map(|x| off(&mut rng, x / k[0], 0.02)).collect();
    ratios[0] = 1.0;
    let prior_k: Vec<f64> = ratios.iter().map(|r| 0.94 * k[0] * r).collect();
    let prior_b: Vec<f64> = b.iter().map(|x| 1.2 * x).collect();
    // Odd lengths get no damping prior: phase 2's B, when not identified, then falls
    // back to a 1 % damping ratio at the first mode.
    let damping_line = if n % 2 == 1 {
        String::new()
    } else {
        format!("damping_nms_per_rad = {}\n", list(&prior_b))
    };
    // The model's first free-motor mode, for the input design.
    let chain = flexsense_sim::Chain {
        inertias: model_j.clone(),
        links: prior_k
            .iter()
            .zip(&prior_b)
            .map(|(&stiffness, &damping)| flexsense_sim::Link { stiffness, damping })
            .collect(),
        ..Default::default()
    };
    let w1 = flexsense_sim::modal_analysis(2.09e-5, &chain).flexible[0].natural_frequency;
    let lines: Vec<f64> = [0.05, 0.09, 0.13].iter().map(|f| f * w1).collect();
    let torque_w = 0.04 * w1;
    let lines_text: String = lines
        .iter()
        .map(|w| format!("    {{ amplitude = 0.6, frequency_rad_per_s = {w:e} }},\n"))
        .collect();
    format!(
        r#"[scenario]
name = "random_chain_{n}"
description = "random chain, seed {seed}"
seed = {seed}

[plant.actuator]
inertia_kgm2 = 2.4035e-5
torque_constant_nm_per_a = 0.0418
pole_pairs = 4
ripple = [{{ order = 6, cos = 0.02, sin = -0.012 }}, {{ order = 12, cos = 0.006, sin = 0.004 }}]
viscous_friction_nms_per_rad = 2e-5
coulomb_friction_nm = 1e-4
coulomb_velocity_scale_rad_per_s = 0.1

[plant.chain]
inertias_kgm2 = {}
stiffness_nm_per_rad = {}
damping_nms_per_rad = {}

[plant.sensors]
preset = "lab"

[model.actuator]
inertia_kgm2 = 2.09e-5
torque_constant_nm_per_a = 0.0406
basis = ["current", "velocity", "acceleration", "coulomb", "ripple:6"]
coulomb_velocity_scale_rad_per_s = 0.05

[model.chain]
inertias_kgm2 = {}
stiffness_ratios = {}
stiffness_nm_per_rad = {}
{damping_line}
[model.sensors]
preset = "lab"
current_noise_std_a = 0.004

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
{lines_text}] }} }}

[run]
duration_s = 10.0
settle_s = 2.0
input = {{ kind = "shaped", shaper = "zvd", signal = {{ kind = "sine", amplitude = 0.1, frequency_rad_per_s = {:e} }} }}

[[run.external_torques]]
mass = {n}
signal = {{ kind = "sine", amplitude = 0.02, frequency_rad_per_s = {torque_w:e} }}

[estimators]
bandwidth_rad_per_s = 300.0
differentiator = {{ kind = "filtered", bandwidth_rad_per_s = 80.0 }}
methods = ["paper", "rigid", "kalman"]
"#,
        list(&j),
        list(&k),
        list(&b),
        list(&model_j),
        list(&ratios),
        list(&prior_k),
        0.6 * torque_w,
    )
}

#[test]
fn random_chains_of_one_to_eight_masses_complete_with_a_full_report() {
    let mut worst: f64 = 0.0;
    for n in 1..=8 {
        let seed = 1000 + n as u64;
        let text = scenario_text(n, seed);
        let path = std::path::Path::new("random_chain.toml");
        let s = scenario::parse(path, text.clone().into_bytes())
            .unwrap_or_else(|e| panic!("n = {n}: {e}\n{text}"));
        let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("n = {n}: {e}"));
        let outcome = simulated::execute(&plan, &mut |_, _| {})
            .unwrap_or_else(|e| panic!("n = {n}: the run failed: {e:#}"));
        for w in &outcome.warnings {
            println!("n = {n}: warning: {w}");
        }
        for p in &outcome.parameters {
            assert!(p.estimate.is_finite(), "n = {n}: {p:?}");
        }
        for m in ["paper", "rigid", "kalman"] {
            let s = outcome
                .signals
                .iter()
                .find(|s| s.name == "external_torque" && s.method == m)
                .unwrap_or_else(|| panic!("n = {n}: no external torque from {m}"));
            assert!(
                s.rmse.is_finite() && s.nrmse.is_some_and(f64::is_finite),
                "n = {n}: {s:?}"
            );
            println!(
                "n = {n}: external torque {m}: {:.1} % NRMSE",
                100.0 * s.nrmse.unwrap()
            );
            if m == "paper" {
                let g = outcome
                    .parameters
                    .iter()
                    .find(|p| p.name == "noise_gain" && p.method == "paper")
                    .expect("the paper chain's noise gain");
                println!("n = {n}: paper noise gain {:.3}", g.estimate);
                // The default differentiator keeps the chain quiet (measured: at most 3.3).
                assert!(g.estimate < 6.6, "n = {n}: {g:?}");
                assert!(
                    !outcome
                        .warnings
                        .iter()
                        .any(|w| w.starts_with("paper: its chain amplifies")),
                    "n = {n}"
                );
            }
            if m == "kalman" {
                assert!(s.nrmse.unwrap() < KALMAN_BOUND, "n = {n}: {s:?}");
            }
        }
        assert!(
            outcome
                .signals
                .iter()
                .any(|s| s.name == format!("mass{n}.deflection"))
        );
        let k = outcome
            .parameters
            .iter()
            .find(|p| p.name == "stiffness" && p.method == "corrected")
            .expect("corrected k");
        let e = k.rel_error.expect("a truth");
        println!(
            "n = {n}: corrected k {:+.2} %",
            100.0 * (k.estimate / k.truth.unwrap() - 1.0)
        );
        worst = worst.max(e);
    }
    println!("worst |k error| {:.2} %", 100.0 * worst);
    assert!(worst < STIFFNESS_BOUND, "worst k error {worst}");
}

/// A chain too long for the differentiator it was given: the sweep scenario's plant with
/// 13 equal masses and the external torque on the last, `g_d` = 150 rad/s. Each paper
/// stage multiplies the reflected torque's noise by about `J g_d²/k` ≈ 7.5, so the
/// external torque's noise gain is about 5.5e10 and the paper's estimate is noise
/// (measured: 1.3e8 × the zero estimate's error). The run must say so, and the
/// bandwidth the warning names must bring the paper's external torque back below the
/// zero estimate's error (measured there: NRMSE 73 %, Kalman 16 %).
#[test]
fn a_chain_too_long_for_its_differentiator_is_named_with_a_bandwidth_that_works() {
    let base = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sweep_small.toml"),
    )
    .unwrap();
    let masses = |j: &str| format!("[{}]", vec![j; 13].join(", "));
    let text = base
        .replace(
            "inertias_kgm2 = [5.1529e-4, 5.1529e-4, 6.1927e-4]",
            &format!("inertias_kgm2 = {}", masses("5.1529e-4")),
        )
        .replace(
            "inertias_kgm2 = [5.2508e-4, 5.0498e-4, 6.3475e-4]",
            &format!("inertias_kgm2 = {}", masses("5.2e-4")),
        )
        .replace("mass = 3\n", "mass = 13\n");
    assert!(text.contains("mass = 13") && text.contains("bandwidth_rad_per_s = 150.0 }"));
    let run = |text: &str| {
        let s = scenario::parse(
            std::path::Path::new("thirteen.toml"),
            text.as_bytes().to_vec(),
        )
        .unwrap();
        let plan = convert::plan(&s, None).unwrap();
        simulated::execute(&plan, &mut |_, _| {}).unwrap()
    };
    let paper_nrmse = |o: &simulated::Outcome| {
        o.signals
            .iter()
            .find(|s| s.name == "external_torque" && s.method == "paper")
            .and_then(|s| s.nrmse)
            .expect("the paper's external torque")
    };
    let gain = |o: &simulated::Outcome| {
        o.parameters
            .iter()
            .find(|p| p.name == "noise_gain" && p.method == "paper")
            .expect("the paper chain's noise gain")
            .estimate
    };
    let loud = run(&text);
    let warning = loud
        .warnings
        .iter()
        .find(|w| w.starts_with("paper: its chain amplifies"))
        .unwrap_or_else(|| panic!("no noise-gain warning in {:?}", loud.warnings));
    println!("{warning}");
    assert!(gain(&loud) > 1e10, "gain {}", gain(&loud));
    assert!(paper_nrmse(&loud) > 1e3, "{}", paper_nrmse(&loud));
    let suggested: f64 = warning
        .split("bandwidth_rad_per_s = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no bandwidth in: {warning}"));
    assert!(suggested > 30.0 && suggested < 150.0, "{suggested}");
    let quiet = run(&text.replace(
        "bandwidth_rad_per_s = 150.0 }",
        &format!("bandwidth_rad_per_s = {suggested} }}"),
    ));
    assert!(
        !quiet
            .warnings
            .iter()
            .any(|w| w.starts_with("paper: its chain amplifies")),
        "{:?}",
        quiet.warnings
    );
    assert!(
        gain(&quiet) <= 100.0 && gain(&quiet) > 50.0,
        "{}",
        gain(&quiet)
    );
    let nrmse = paper_nrmse(&quiet);
    println!("at g_d = {suggested}: paper external torque NRMSE {nrmse}");
    assert!(nrmse < 1.0, "{nrmse}");
}

/// A fast, heavily damped end mass (1e-6 kg·m² on 2 N·m/rad and 0.16 N·m·s/rad: a real
/// pole at -1.6e5 rad/s, 160 times the 1 kHz sample rate). Both Kalman gains track the
/// tip torque and report a finite σ. Before, the process noise came out indefinite
/// (Van Loan's exponential over the whole step holds e^160): the steady-state gain
/// ended with "residual inf", the time-varying one with τ̂ = 0 and a deflection σ of
/// 7e25 rad. Measured: the external torque 3.5 % with both gains (the paper's 5.9 %),
/// the end mass's deflection 9.4 %.
#[test]
fn a_fast_overdamped_end_mass_is_tracked_by_both_kalman_gains() {
    let base = r#"
[scenario]
name = "fast_overdamped"
seed = 7

[plant.actuator]
inertia_kgm2 = 2.4e-5
torque_constant_nm_per_a = 0.0418
ripple = [{ order = 6, cos = 0.02, sin = -0.012 }]
viscous_friction_nms_per_rad = 2e-5
coulomb_friction_nm = 1e-4
coulomb_velocity_scale_rad_per_s = 0.1

[plant.chain]
inertias_kgm2 = [0.001, 1e-06]
stiffness_nm_per_rad = 2.0
damping_nms_per_rad = 0.16

[plant.sensors]
preset = "lab"

[model.actuator]
inertia_kgm2 = 2.09e-5
torque_constant_nm_per_a = 0.0406
basis = ["current", "velocity", "acceleration", "coulomb", "ripple:6"]
coulomb_velocity_scale_rad_per_s = 0.05

[model.chain]
inertias_kgm2 = [0.00102, 1.02e-06]
stiffness_nm_per_rad = 1.9
damping_nms_per_rad = 0.192

[model.sensors]
preset = "lab"

[run]
duration_s = 4.0
settle_s = 1.0
input = { kind = "sine", amplitude = 0.1, frequency_rad_per_s = 1.3 }

[[run.external_torques]]
mass = 2
signal = { kind = "sine", amplitude = 0.02, frequency_rad_per_s = 2.0 }

[estimators]
methods = ["paper", "kalman"]
"#;
    for gain in ["steady_state", "time_varying"] {
        let text =
            format!("{base}kalman = {{ torque_scale_uncertainty = 0.05, gain = \"{gain}\" }}\n");
        let s = scenario::parse(
            std::path::Path::new("fast_overdamped.toml"),
            text.into_bytes(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
        let o = simulated::execute(&plan, &mut |_, _| {})
            .unwrap_or_else(|e| panic!("{gain}: the run failed: {e:#}"));
        let signal = |name: &str, method: &str| {
            o.signals
                .iter()
                .find(|s| s.name == name && s.method == method)
                .unwrap_or_else(|| panic!("{gain}: no {name} from {method}"))
        };
        let tau = signal("external_torque", "kalman");
        let paper = signal("external_torque", "paper").nrmse.unwrap();
        let nrmse = tau.nrmse.unwrap();
        assert!(
            nrmse < 0.07 && nrmse < paper,
            "{gain}: {nrmse} (paper {paper})"
        );
        let d = signal("mass2.deflection", "kalman");
        assert!(d.nrmse.is_some_and(|e| e < 0.19), "{gain}: {d:?}");
        for s in [tau, d] {
            assert!(
                s.mean_std
                    .is_some_and(|m| m.is_finite() && m < 10.0 * s.rmse),
                "{gain}: {s:?}"
            );
        }
    }
}
