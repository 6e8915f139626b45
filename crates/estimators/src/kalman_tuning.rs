//! Tuning the Kalman estimator from the run's own measurements: the external
//! torque's process-noise intensity and its model chosen by the innovation
//! likelihood, offline. No truth is used, so it runs on rig logs as on
//! simulated runs.
//!
//! For a steady-state filter the innovations `e_k = y_k - ŷ_{k|k-1}` of a
//! model that describes the data are white with the variance `S = C P Cᵀ + R`
//! the Riccati equation predicts, and the log-likelihood of the record is
//!
//! ```text
//! ℓ = -½ Σ_k (ln 2πS + e_k²/S)      (k after the settling samples)
//! ```
//!
//! Too little process noise makes the filter lag the torque, so the
//! innovations grow beyond `S`; too much makes `S` large for innovations that
//! stay small: `ℓ` peaks between the two. [`tune_by_likelihood`] evaluates `ℓ`
//! on a log grid of the intensity (a decade apart by default) for every
//! [`TorqueFamily`] asked for, refines the best grid point by golden-section
//! search on the log intensity, and keeps the family and intensity with the
//! largest `ℓ` (each family has one free parameter, so the likelihoods compare
//! directly). It reports every evaluation, whether the maximum sits at the edge
//! of the searched range (then the range, not the data, chose it), and the mean
//! normalized innovation squared `NIS = mean(e²/S)`, which is 1 for a filter
//! whose covariance matches its errors. The grid's points (and the first two
//! golden-section points) are evaluated in parallel (rayon); the result does not
//! depend on the number of threads.
//!
//! Then the model-torque floor (`model_torque_std`, an unmodelled torque on
//! every body: what the model's parameter errors leave) is searched the same
//! way at the chosen model, and the model's intensity refined again within a
//! decade at that floor; the best evaluation of the chosen family is kept. A
//! floor the likelihood wants is what makes the reported σ match the errors
//! of a model that is not exact. The current noise and the encoder stay as
//! configured: they come from the sensors' datasheet.
//!
//! The likelihood is the main encoder's (`y` = [`KalmanConfig::encoder_dof`]'s
//! angle): the search leaves [`KalmanConfig::extra_sensors`] out, and the model
//! it chooses is then used with them.

use crate::actuator_identification::ActuatorReport;
use crate::error::EstimatorError;
use crate::kalman::{
    GainMode, KalmanConfig, KalmanError, KalmanEstimator, MAX_HARMONIC_LINES, TorqueModel,
    dominant_frequency, spectral_lines,
};
use crate::sample::MeasuredSample;
use rayon::prelude::*;

/// An external-torque model whose one intensity is tuned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TorqueFamily {
    /// [`TorqueModel::RandomWalk`]; the intensity is `torque_rate`, N·m/s.
    RandomWalk,
    /// [`TorqueModel::Harmonic`] at `ω_0 = 0` (integrated random walk); the
    /// intensity is `torque_acceleration`, N·m/s².
    ConstantRate,
    /// [`TorqueModel::Harmonic`] at the [`dominant_frequency`] of the best
    /// constant-rate filter's torque estimate (searched only with
    /// `ConstantRate`, after it); the intensity is `torque_acceleration`, N·m/s².
    Harmonic,
    /// [`TorqueModel::Harmonics`]: a constant-rate term (a line at 0) plus the
    /// strongest [`BANK_LINES`] lines ([`spectral_lines`], at least
    /// [`BANK_MIN_RELATIVE`] of the strongest's magnitude) of the best constant-rate
    /// filter's torque estimate; searched only with `ConstantRate`, after it, and
    /// only where two lines or more are found (one is the `Harmonic` family). The
    /// intensity is every line's `torque_acceleration`, N·m/s².
    Harmonics,
}

/// Most nonzero lines of the [`TorqueFamily::Harmonics`] bank (beside its line at 0).
pub const BANK_LINES: usize = MAX_HARMONIC_LINES - 1;

/// The weakest line the bank takes, relative to the strongest's magnitude.
pub const BANK_MIN_RELATIVE: f64 = 0.25;

impl TorqueFamily {
    /// The name scenario files use.
    pub const fn as_str(self) -> &'static str {
        match self {
            TorqueFamily::RandomWalk => "random_walk",
            TorqueFamily::ConstantRate => "constant_rate",
            TorqueFamily::Harmonic => "harmonic",
            TorqueFamily::Harmonics => "harmonics",
        }
    }

    /// The model at `intensity` (and `frequency`, rad/s, for `Harmonic`; ignored
    /// otherwise; `Harmonics` gives a bank of one line at `frequency`: build a bank
    /// with [`TorqueModel::Harmonics`]).
    pub fn model(self, intensity: f64, frequency: f64) -> TorqueModel {
        match self {
            TorqueFamily::Harmonics => TorqueModel::Harmonics {
                frequencies: [frequency, 0.0, 0.0, 0.0],
                lines: 1,
                torque_acceleration: intensity,
            },
            TorqueFamily::RandomWalk => TorqueModel::RandomWalk {
                torque_rate: intensity,
            },
            TorqueFamily::ConstantRate => TorqueModel::Harmonic {
                frequency: 0.0,
                torque_acceleration: intensity,
            },
            TorqueFamily::Harmonic => TorqueModel::Harmonic {
                frequency,
                torque_acceleration: intensity,
            },
        }
    }

    /// The intensity's name: `torque_rate` (random walk) or `torque_acceleration`.
    pub const fn intensity_name(self) -> &'static str {
        match self {
            TorqueFamily::RandomWalk => "torque_rate",
            TorqueFamily::ConstantRate | TorqueFamily::Harmonic | TorqueFamily::Harmonics => {
                "torque_acceleration"
            }
        }
    }

    /// The intensity's unit.
    pub const fn unit(self) -> &'static str {
        match self {
            TorqueFamily::RandomWalk => "N·m/s",
            TorqueFamily::ConstantRate | TorqueFamily::Harmonic | TorqueFamily::Harmonics => {
                "N·m/s²"
            }
        }
    }
}

/// What to search.
#[derive(Debug, Clone, PartialEq)]
pub struct TuningSearch {
    /// The families to compare (at least one).
    pub families: Vec<TorqueFamily>,
    /// Search range of `torque_rate`, N·m/s (`lo < hi`, both > 0).
    pub rate_range: (f64, f64),
    /// Search range of `torque_acceleration`, N·m/s² (`lo < hi`, both > 0).
    pub acceleration_range: (f64, f64),
    /// Samples at the start of the record left out of `ℓ` (the filter's start-up).
    pub skip: usize,
    /// Golden-section steps after the grid (each narrows the bracket by 0.618).
    pub refinements: usize,
    /// Spacing of the log grid, decades (> 0); the golden-section search then
    /// works between the best grid point's neighbours.
    pub grid_decades: f64,
    /// Most samples `ℓ` is summed over (≥ 16). A longer record is scored on
    /// [`TUNING_BLOCKS`] blocks spread evenly over it, each filtered from `skip`
    /// samples before it (the filter's start-up, not scored), so one tuning costs
    /// about `(max_samples + blocks·skip)` filter steps per evaluation whatever
    /// the record's length.
    pub max_samples: usize,
    /// Search range of the model-torque floor `model_torque_std`, N·m (`None`: keep the
    /// configured one). Searched after the family and its intensity, which are then
    /// refined again within a decade.
    pub model_torque_range: Option<(f64, f64)>,
}

/// The number of blocks a long record is scored on ([`TuningSearch::max_samples`]).
pub const TUNING_BLOCKS: usize = 4;

impl TuningSearch {
    /// All four families over wide ranges: `torque_rate` 1e-4..1e3 N·m/s,
    /// `torque_acceleration` 1e-3..1e5 N·m/s² (a 0.01 N·m sine at 2 rad/s needs
    /// 0.02 N·m/s and 0.04 N·m/s²; a 0.05 N·m pulse of 50 ms about 1 N·m/s and 20 N·m/s²),
    /// a grid a decade apart, 8 golden-section steps, at most 30 000 scored samples
    /// (half a minute at 1 kHz), then `model_torque_std` over 1e-7..1e-2 N·m.
    pub fn new(skip: usize) -> Self {
        Self {
            families: vec![
                TorqueFamily::RandomWalk,
                TorqueFamily::ConstantRate,
                TorqueFamily::Harmonic,
                TorqueFamily::Harmonics,
            ],
            rate_range: (1e-4, 1e3),
            acceleration_range: (1e-3, 1e5),
            skip,
            refinements: 8,
            max_samples: 30_000,
            grid_decades: 1.0,
            model_torque_range: Some((1e-7, 1e-2)),
        }
    }
}

/// One evaluated candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The family.
    pub family: TorqueFamily,
    /// The model evaluated (its intensity, and its lines for the harmonic families).
    pub model: TorqueModel,
    /// The model-torque floor ([`crate::kalman::KalmanTuning::model_torque_std`]), N·m.
    pub model_torque_std: f64,
    /// Mean log-likelihood per sample, `ℓ / samples` (`-∞` when the filter could not be built).
    pub log_likelihood: f64,
    /// Mean normalized innovation squared `e²/S` (1 for a consistent filter).
    pub nis: f64,
}

impl Candidate {
    /// The model's intensity (unit: [`TorqueFamily::unit`]).
    pub fn intensity(&self) -> f64 {
        self.model.intensity()
    }

    /// The harmonic model's frequency, rad/s (0 for the other models).
    pub fn frequency(&self) -> f64 {
        match self.model {
            TorqueModel::Harmonic { frequency, .. } => frequency,
            _ => 0.0,
        }
    }
}

/// The outcome of [`tune_by_likelihood`].
#[derive(Debug, Clone, PartialEq)]
pub struct TuningReport {
    /// The configuration with the chosen model (everything else as given).
    pub config: KalmanConfig,
    /// The chosen candidate.
    pub chosen: Candidate,
    /// True when the chosen intensity is the end of its search range.
    pub at_range_edge: bool,
    /// Every evaluation, in order.
    pub evaluated: Vec<Candidate>,
    /// Samples `ℓ` was summed over.
    pub samples: usize,
}

impl std::fmt::Display for TuningReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = &self.chosen;
        writeln!(
            f,
            "Kalman tuning by innovation likelihood ({} samples, {} evaluations):",
            self.samples,
            self.evaluated.len()
        )?;
        writeln!(
            f,
            "  chosen: {}{} at {:.4e} {}, model torque {:.3e} N·m (mean log-likelihood {:.6}, NIS {:.3}){}",
            c.family.as_str(),
            at_frequency(c),
            c.intensity(),
            c.family.unit(),
            c.model_torque_std,
            c.log_likelihood,
            c.nis,
            if self.at_range_edge {
                " — at the edge of the searched range"
            } else {
                ""
            }
        )?;
        for family in [
            TorqueFamily::RandomWalk,
            TorqueFamily::ConstantRate,
            TorqueFamily::Harmonic,
            TorqueFamily::Harmonics,
        ] {
            if let Some(best) = self
                .evaluated
                .iter()
                .filter(|e| e.family == family)
                .max_by(|a, b| a.log_likelihood.total_cmp(&b.log_likelihood))
            {
                writeln!(
                    f,
                    "  best {}{}: {:.4e} {} (mean log-likelihood {:.6}, NIS {:.3})",
                    family.as_str(),
                    at_frequency(best),
                    best.intensity(),
                    family.unit(),
                    best.log_likelihood,
                    best.nis
                )?;
            }
        }
        Ok(())
    }
}

fn at_frequency(c: &Candidate) -> String {
    match c.model {
        TorqueModel::Harmonic { frequency, .. } if c.family == TorqueFamily::Harmonic => {
            format!(" at {frequency:.4} rad/s")
        }
        TorqueModel::Harmonics {
            frequencies, lines, ..
        } => {
            let w: Vec<String> = frequencies[..lines]
                .iter()
                .map(|w| format!("{w:.4}"))
                .collect();
            format!(" at {} rad/s", w.join(", "))
        }
        _ => String::new(),
    }
}

/// The `(first filtered, first scored, end)` sample ranges `ℓ` is summed over.
fn blocks(len: usize, skip: usize, max_samples: usize) -> Vec<(usize, usize, usize)> {
    let avail = len - skip;
    if avail <= max_samples {
        return vec![(0, skip, len)];
    }
    let scored = max_samples / TUNING_BLOCKS;
    (0..TUNING_BLOCKS)
        .map(|b| {
            let start = skip + b * (avail - scored) / (TUNING_BLOCKS - 1);
            (start - skip, start, start + scored)
        })
        .collect()
}

/// Mean log-likelihood and NIS over `blocks` under `config` (steady-state gain).
/// `None` when the filter cannot be built (its Riccati equation does not converge).
fn evaluate(
    config: &KalmanConfig,
    report: &ActuatorReport,
    record: &[MeasuredSample],
    blocks: &[(usize, usize, usize)],
) -> Result<Option<(f64, f64)>, KalmanError> {
    let mut kf = match KalmanEstimator::new(config.clone(), report) {
        Ok(k) => k,
        Err(KalmanError::RiccatiNotConverged { .. }) => return Ok(None),
        Err(e) => return Err(e),
    };
    let d = config.encoder_dof;
    let s = kf.steady_state_covariance()[(d, d)] + kf.model().measurement_variance;
    let (mut sum_e2, mut count) = (0.0, 0usize);
    for &(first, scored, end) in blocks {
        kf.reset();
        for (k, sample) in record[first..end].iter().enumerate() {
            let e = kf.step(sample).innovation;
            if first + k >= scored {
                sum_e2 += e * e;
                count += 1;
            }
        }
    }
    let nis = sum_e2 / s / count as f64;
    let ll = -0.5 * ((std::f64::consts::TAU * s).ln() + nis);
    Ok(ll.is_finite().then_some((ll, nis)))
}

/// The candidate `steady` with the torque model `model` (of `family`) makes; its
/// mean log-likelihood is `-∞` when the filter cannot be built.
fn score(
    steady: &KalmanConfig,
    family: TorqueFamily,
    model: TorqueModel,
    report: &ActuatorReport,
    record: &[MeasuredSample],
    blocks: &[(usize, usize, usize)],
) -> Result<Candidate, KalmanError> {
    let mut config = steady.clone();
    config.tuning.torque_model = model;
    let (ll, nis) =
        evaluate(&config, report, record, blocks)?.unwrap_or((f64::NEG_INFINITY, f64::NAN));
    Ok(Candidate {
        family,
        model,
        model_torque_std: steady.tuning.model_torque_std,
        log_likelihood: ll,
        nis,
    })
}

/// One evaluation of a search: the candidate at a log10 value.
type Evaluation<'a> = dyn Fn(f64) -> Result<Candidate, KalmanError> + Sync + 'a;

/// The log10 value maximizing the log-likelihood of `eval` over `range`: a grid
/// `spacing` decades apart (its points evaluated in parallel), then golden-section
/// steps around the best grid point. Every evaluation is appended to `evaluated`, in
/// the order a sequential search would make them (the result does not depend on
/// the number of threads). Returns the best value and whether it is an end of the
/// range.
fn maximize(
    eval: &Evaluation<'_>,
    (lo, hi): (f64, f64),
    refinements: usize,
    spacing: f64,
    evaluated: &mut Vec<Candidate>,
) -> Result<(f64, bool), KalmanError> {
    let (a, b) = (lo.log10(), hi.log10());
    let points = ((b - a) / spacing).ceil().max(1.0) as usize + 1;
    let grid: Vec<f64> = (0..points)
        .map(|j| a + (b - a) * j as f64 / (points - 1) as f64)
        .collect();
    let grid_candidates: Vec<Result<Candidate, KalmanError>> =
        grid.par_iter().map(|&g| eval(g)).collect();
    let mut values = Vec::with_capacity(points);
    for c in grid_candidates {
        let c = c?;
        values.push(c.log_likelihood);
        evaluated.push(c);
    }

    let j = (0..points)
        .max_by(|&x, &y| values[x].total_cmp(&values[y]))
        .expect("at least two grid points");
    let (mut x_best, mut f_best) = (grid[j], values[j]);
    let edge = (j == 0 || j == points - 1) && f_best.is_finite();
    if edge || !f_best.is_finite() {
        return Ok((x_best, edge));
    }
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut l, mut r) = (grid[j - 1], grid[j + 1]);
    let mut c = r - phi * (r - l);
    let mut d = l + phi * (r - l);
    let (first, second) = rayon::join(|| eval(c), || eval(d));
    let (first, second) = (first?, second?);
    evaluated.extend([first, second]);
    let (mut fc, mut fd) = (first.log_likelihood, second.log_likelihood);
    let mut f = |x: f64| -> Result<f64, KalmanError> {
        let c = eval(x)?;
        evaluated.push(c);
        Ok(c.log_likelihood)
    };
    for _ in 0..refinements {
        if fc >= fd {
            r = d;
            d = c;
            fd = fc;
            c = r - phi * (r - l);
            fc = f(c)?;
        } else {
            l = c;
            c = d;
            fc = fd;
            d = l + phi * (r - l);
            fd = f(d)?;
        }
    }
    for (x, v) in [(c, fc), (d, fd)] {
        if v > f_best {
            (x_best, f_best) = (x, v);
        }
    }
    Ok((x_best, false))
}

fn check_range(name: &'static str, (lo, hi): (f64, f64)) -> Result<(), EstimatorError> {
    if lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo {
        Ok(())
    } else {
        Err(EstimatorError::InvalidParameter {
            name,
            value: if lo.is_finite() && lo > 0.0 { hi } else { lo },
            requirement: "a range 0 < lo < hi, finite",
        })
    }
}

/// Choose the external-torque model and intensity of `config` by the
/// innovation likelihood of `record` (module docs). The search always uses the
/// steady-state gain; the returned configuration keeps `config.gain`.
pub fn tune_by_likelihood(
    config: &KalmanConfig,
    report: &ActuatorReport,
    record: &[MeasuredSample],
    search: &TuningSearch,
) -> Result<TuningReport, KalmanError> {
    if search.families.is_empty() {
        return Err(EstimatorError::Unsupported(
            "the Kalman tuning search needs at least one torque model",
        )
        .into());
    }
    if !(search.grid_decades.is_finite() && search.grid_decades > 0.0) {
        return Err(EstimatorError::InvalidParameter {
            name: "tuning grid spacing (decades)",
            value: search.grid_decades,
            requirement: "finite and > 0",
        }
        .into());
    }
    check_range("torque rate search range", search.rate_range)?;
    check_range(
        "torque acceleration search range",
        search.acceleration_range,
    )?;
    let samples = record.len().saturating_sub(search.skip);
    if search.max_samples < 16 {
        return Err(EstimatorError::InvalidParameter {
            name: "tuning max_samples",
            value: search.max_samples as f64,
            requirement: "at least 16",
        }
        .into());
    }
    if samples < 16 {
        return Err(EstimatorError::RecordTooShort {
            needed: search.skip + 16,
            got: record.len(),
        }
        .into());
    }
    let blocks = blocks(record.len(), search.skip, search.max_samples);
    let samples: usize = blocks.iter().map(|(_, scored, end)| end - scored).sum();
    let mut steady = config.clone();
    steady.gain = GainMode::SteadyState;
    // The likelihood is the main encoder's: the extra sensors are left out of the
    // search (module docs), and the chosen model is used with them.
    steady.extra_sensors.clear();
    let mut evaluated: Vec<Candidate> = Vec::new();
    let mut best: Option<(Candidate, bool)> = None;
    let mut best_constant_rate: Option<Candidate> = None;
    // The best constant-rate filter's torque estimate, where the lines are looked for.
    let mut constant_rate_torque: Option<Vec<f64>> = None;
    for &family in &search.families {
        let base = match family {
            TorqueFamily::Harmonic | TorqueFamily::Harmonics => {
                let Some(c) = best_constant_rate else {
                    continue;
                };
                if constant_rate_torque.is_none() {
                    steady.tuning.torque_model = c.model;
                    constant_rate_torque = Some(
                        KalmanEstimator::new(steady.clone(), report)?
                            .filter(record)
                            .iter()
                            .map(|e| e.external_torque)
                            .collect(),
                    );
                }
                let tau = constant_rate_torque.as_deref().unwrap_or(&[]);
                if family == TorqueFamily::Harmonic {
                    match dominant_frequency(tau, config.sample_period, search.skip) {
                        Some(w) if w > 0.0 => family.model(1.0, w),
                        _ => continue,
                    }
                } else {
                    let lines = spectral_lines(
                        tau,
                        config.sample_period,
                        search.skip,
                        BANK_LINES,
                        BANK_MIN_RELATIVE,
                    );
                    if lines.len() < 2 {
                        continue;
                    }
                    let mut frequencies = [0.0; MAX_HARMONIC_LINES];
                    frequencies[1..=lines.len()].copy_from_slice(&lines);
                    TorqueModel::Harmonics {
                        frequencies,
                        lines: lines.len() + 1,
                        torque_acceleration: 1.0,
                    }
                }
            }
            _ => family.model(1.0, 0.0),
        };
        let range = match family {
            TorqueFamily::RandomWalk => search.rate_range,
            TorqueFamily::ConstantRate | TorqueFamily::Harmonic | TorqueFamily::Harmonics => {
                search.acceleration_range
            }
        };
        let eval = |log_i: f64| {
            let m = base.with_intensity(10f64.powf(log_i));
            score(&steady, family, m, report, record, &blocks)
        };
        let (x_best, edge) = maximize(
            &eval,
            range,
            search.refinements,
            search.grid_decades,
            &mut evaluated,
        )?;
        let candidate = *evaluated
            .iter()
            .rev()
            .find(|e| e.family == family && e.intensity() == 10f64.powf(x_best))
            .expect("the best point was evaluated");
        if family == TorqueFamily::ConstantRate {
            best_constant_rate = Some(candidate);
        }
        if best
            .as_ref()
            .is_none_or(|(b, _)| candidate.log_likelihood > b.log_likelihood)
        {
            best = Some((candidate, edge));
        }
    }
    let (mut chosen, at_range_edge) = best.expect("at least one family");
    if !chosen.log_likelihood.is_finite() {
        return Err(KalmanError::RiccatiNotConverged {
            iterations: 0,
            residual: f64::NAN,
        });
    }
    if let (Some(range), false) = (search.model_torque_range, at_range_edge) {
        check_range("model torque std search range", range)?;
        let (family, model) = (chosen.family, chosen.model);
        // The model-torque floor at the chosen model...
        let eval_floor = |log_s: f64| {
            let mut c = steady.clone();
            c.tuning.model_torque_std = 10f64.powf(log_s);
            score(&c, family, model, report, record, &blocks)
        };
        let (log_s, _) = maximize(
            &eval_floor,
            range,
            search.refinements,
            search.grid_decades,
            &mut evaluated,
        )?;
        // ...then the intensity again, within a decade, at that floor.
        steady.tuning.model_torque_std = 10f64.powf(log_s);
        let eval_intensity = |log_i: f64| {
            let m = model.with_intensity(10f64.powf(log_i));
            score(&steady, family, m, report, record, &blocks)
        };
        let l = chosen.intensity().log10();
        maximize(
            &eval_intensity,
            (10f64.powf(l - 1.0), 10f64.powf(l + 1.0)),
            search.refinements,
            0.5,
            &mut evaluated,
        )?;
        if let Some(b) = evaluated
            .iter()
            .filter(|e| e.family == family)
            .max_by(|a, b| a.log_likelihood.total_cmp(&b.log_likelihood))
        {
            chosen = *b;
        }
    }
    let mut config = config.clone();
    config.tuning.torque_model = chosen.model;
    config.tuning.model_torque_std = chosen.model_torque_std;
    Ok(TuningReport {
        config,
        chosen,
        at_range_edge,
        evaluated,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disturbance_observer::ObserverConfig;
    use crate::flexible_motion_observer::ChainParameters;

    #[test]
    fn a_long_record_is_scored_on_spread_blocks_with_their_start_up() {
        assert_eq!(blocks(1000, 100, 5000), vec![(0, 100, 1000)]);
        let b = blocks(700_000, 2000, 60_000);
        let each = 60_000 / TUNING_BLOCKS;
        assert_eq!(b.len(), TUNING_BLOCKS);
        assert_eq!(b[0], (0, 2000, 2000 + each));
        assert_eq!(
            b[TUNING_BLOCKS - 1].2,
            700_000,
            "the last block ends the record"
        );
        for (first, scored, end) in &b {
            assert_eq!(scored - first, 2000);
            assert_eq!(end - scored, each);
        }
        let scored: usize = b.iter().map(|(_, s, e)| e - s).sum();
        assert_eq!(scored, 60_000);
    }

    #[test]
    fn bad_searches_are_refused_by_name() {
        let dt = 1e-3;
        let chain = ChainParameters::uniform(vec![5e-4, 5e-4], 1.5, 8e-4);
        let config = KalmanConfig::new(chain, dt);
        let report = ActuatorReport::nominal(ObserverConfig::paper(dt));
        let record = vec![MeasuredSample::default(); 100];
        let mut search = TuningSearch::new(10);
        search.families.clear();
        let e = tune_by_likelihood(&config, &report, &record, &search).unwrap_err();
        assert!(e.to_string().contains("at least one torque model"), "{e}");
        let mut search = TuningSearch::new(10);
        search.rate_range = (1.0, 0.5);
        let e = tune_by_likelihood(&config, &report, &record, &search).unwrap_err();
        assert!(e.to_string().contains("torque rate search range"), "{e}");
        let search = TuningSearch::new(90);
        let e = tune_by_likelihood(&config, &report, &record, &search).unwrap_err();
        assert!(e.to_string().contains("record too short"), "{e}");
        let mut search = TuningSearch::new(10);
        search.max_samples = 3;
        let e = tune_by_likelihood(&config, &report, &record, &search).unwrap_err();
        assert!(e.to_string().contains("max_samples"), "{e}");
    }
}
