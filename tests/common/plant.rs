//! The plant of the end-to-end estimator tests, built once here so every test
//! file runs the same model: the paper's Table I chain with the lightly damped
//! reading `B = 8.433e-4`, a true actuator that is not its nominal model
//! (inertia +15 %, 6th and 12th electrical ripple harmonics, viscous and smooth
//! Coulomb friction), ideal (noise-free) sensors with backward-difference
//! velocity, 10 kHz.

use flexsense_estimators::actuator_identification::{
    ActuatorIdentification, ActuatorReport, Anchor, Basis,
};
use flexsense_estimators::disturbance_observer::{NominalActuator as EstNominal, ObserverConfig};
use flexsense_estimators::filters::LowPassCascade;
use flexsense_estimators::sample::{MeasuredSample, SampleTiming};
use flexsense_sim::signal::{Shaper, Sine};
use flexsense_sim::{
    Actuator, Chain, Friction, Harmonic, NominalActuator, Record, Signal, SimConfig, Simulator,
    modal_analysis,
};

/// Control period, s.
pub const DT: f64 = 1e-4;
/// Lightly damped reading of the paper's damping, N·m·s/rad.
pub const DAMPING: f64 = 8.433e-4;
/// Table I stiffness, N·m/rad.
pub const STIFFNESS: f64 = 1.5465;
/// True rotor inertia relative to nominal.
pub const INERTIA_RATIO: f64 = 1.15;
/// Ripple harmonics (electrical order, cos, sin), relative to the mean torque.
pub const RIPPLE: [(u32, f64, f64); 2] = [(6, 0.02, -0.012), (12, 0.006, 0.004)];
/// Pole pairs.
pub const POLE_PAIRS: u32 = 4;
/// Viscous motor friction, N·m·s/rad.
pub const VISCOUS: f64 = 2e-5;
/// Coulomb level, N·m, and its velocity scale, rad/s.
pub const COULOMB: (f64, f64) = (1e-4, 0.1);

/// Table I inertias.
pub fn inertias() -> Vec<f64> {
    Chain::paper_table1(DAMPING).inertias
}

/// The true actuator with its mean torque constant `kt_scale · k_to`.
pub fn actuator(kt_scale: f64) -> Actuator {
    let nominal = NominalActuator::default();
    Actuator {
        inertia: INERTIA_RATIO * nominal.inertia,
        torque_constant: kt_scale * nominal.torque_constant,
        pole_pairs: POLE_PAIRS,
        ripple: RIPPLE
            .iter()
            .map(|&(order, cos, sin)| Harmonic { order, cos, sin })
            .collect(),
        cogging: Vec::new(),
        friction: Friction {
            viscous: VISCOUS,
            coulomb: COULOMB.0,
            coulomb_velocity_scale: COULOMB.1,
        },
        current_loop_bandwidth: None,
        input: flexsense_sim::ActuatorInput::Current,
    }
}

/// A simulator configuration: the given chain and current input, true actuator, ideal sensors.
pub fn config(chain: Chain, input: Signal, kt_scale: f64) -> SimConfig {
    let mut c = SimConfig::new(chain, input);
    c.actuator = actuator(kt_scale);
    c.timing.sample_period = DT;
    c
}

/// Run a configuration for `seconds` (at its own sample period).
pub fn run(config: SimConfig, seconds: f64) -> Record {
    let samples = (seconds / config.timing.sample_period).round() as usize;
    let mut sim = Simulator::new(config).expect("valid simulator configuration");
    sim.run(samples)
}

/// The measured stream of a record, as the estimators take it.
pub fn measured(rec: &Record) -> Vec<MeasuredSample> {
    (0..rec.time.len())
        .map(|k| MeasuredSample {
            current: rec.measured.current[k],
            angle: rec.measured.angle[k],
            velocity: rec.measured.velocity[k],
        })
        .collect()
}

/// Observer settings: the nominal actuator of Table I, `Q` bandwidth `g`.
pub fn observer(g: f64) -> ObserverConfig {
    observer_at(g, DT)
}

/// [`observer`] at sample period `dt`, s.
pub fn observer_at(g: f64, dt: f64) -> ObserverConfig {
    ObserverConfig {
        nominal: EstNominal::PAPER_TABLE1,
        bandwidth: g,
        sample_period: dt,
        timing: SampleTiming::default(),
    }
}

/// The identification basis that matches the plant's actuator model.
pub fn basis() -> Basis {
    let mut b = Basis::paper().with_coulomb(COULOMB.1);
    for &(h, _, _) in &RIPPLE {
        b = b.with_ripple(h, POLE_PAIRS);
    }
    b
}

/// The unloaded-actuator excitation: a slow reversing sine (the motor crosses
/// zero speed, so Coulomb and viscous friction separate) plus faster lines for
/// the inertia.
pub fn unloaded_input() -> Signal {
    Signal::SumOfSines(vec![
        Sine::new(0.03, 0.7),
        Sine::new(0.08, 13.0),
        Sine::new(0.05, 37.0),
        Sine::new(0.04, 83.0),
    ])
}

/// Identify the actuator on a 12 s unloaded record with the given anchor.
pub fn identify_actuator(kt_scale: f64, anchor: Anchor) -> ActuatorReport {
    let rec = run(config(Chain::default(), unloaded_input(), kt_scale), 12.0);
    ActuatorIdentification::new(observer(100.0), basis())
        .anchor(anchor)
        .identify(&measured(&rec))
        .expect("identification of the unloaded actuator")
}

/// ZVD shapers at every flexible mode of the Table I chain driven by the true motor.
pub fn shapers() -> Vec<Shaper> {
    let modes = modal_analysis(INERTIA_RATIO * 2.09e-5, &Chain::paper_table1(DAMPING));
    modes
        .flexible
        .iter()
        .map(|m| Shaper::Zvd {
            frequency: m.natural_frequency,
            damping_ratio: m.damping_ratio,
        })
        .collect()
}

/// The rigid excitation: current lines at 1, 1.5 and 2 rad/s, ZVD-shaped at every mode.
pub fn rigid_input() -> Signal {
    Signal::Shaped {
        signal: Box::new(Signal::SumOfSines(vec![
            Sine::new(0.25, 1.0),
            Sine::new(0.2, 1.5),
            Sine::new(0.15, 2.0),
        ])),
        shapers: shapers(),
    }
}

/// A flexible excitation: lines near and between the modes plus a slow line.
pub fn flexible_input() -> Signal {
    Signal::SumOfSines(vec![
        Sine::new(0.2, 2.5),
        Sine::new(0.15, 21.0),
        Sine::new(0.1, 47.0),
        Sine::new(0.1, 88.0),
        Sine::new(0.08, 160.0),
    ])
}

/// `Σ J_i θ_i / ΣJ` per sample.
pub fn centroid(rec: &Record, of: &[Vec<f64>]) -> Vec<f64> {
    let j = inertias();
    let total: f64 = j.iter().sum();
    (0..rec.time.len())
        .map(|k| (0..j.len()).map(|i| j[i] * of[i][k]).sum::<f64>() / total)
        .collect()
}

/// RMSE / RMS of the truth over `from..`, comparing `estimate[k + lag]` with `truth[k]`.
pub fn nrmse(estimate: &[f64], truth: &[f64], lag: usize, from: usize) -> f64 {
    let n = truth.len().min(estimate.len() - lag);
    let (mut se, mut st) = (0.0, 0.0);
    for k in from..n {
        se += (estimate[k + lag] - truth[k]).powi(2);
        st += truth[k].powi(2);
    }
    (se / st).sqrt()
}

/// RMSE / RMS after removing each series' mean and linear trend (so a drifting
/// motion does not flatter the metric).
pub fn nrmse_detrended(estimate: &[f64], truth: &[f64], lag: usize, from: usize) -> f64 {
    let n = truth.len().min(estimate.len() - lag);
    let e: Vec<f64> = (from..n).map(|k| estimate[k + lag] - truth[k]).collect();
    let t: Vec<f64> = truth[from..n].to_vec();
    let detrend = |x: &[f64]| -> Vec<f64> {
        let m = x.len() as f64;
        let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
        for (i, y) in x.iter().enumerate() {
            let xi = i as f64;
            sx += xi;
            sy += y;
            sxx += xi * xi;
            sxy += xi * y;
        }
        let b = (m * sxy - sx * sy) / (m * sxx - sx * sx);
        let a = (sy - b * sx) / m;
        x.iter()
            .enumerate()
            .map(|(i, y)| y - a - b * i as f64)
            .collect()
    };
    let (e, t) = (detrend(&e), detrend(&t));
    let se: f64 = e.iter().map(|x| x * x).sum();
    let st: f64 = t.iter().map(|x| x * x).sum();
    (se / st).sqrt()
}

/// Pass a truth series through a reference low-pass.
pub fn filtered(filter: &LowPassCascade, truth: &[f64]) -> Vec<f64> {
    filter.filter(truth)
}
