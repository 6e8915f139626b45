//! A simulated experiment: the simulator runs each phase on the plant (the truth), the
//! drive's measurements go through [`crate::estimation`] exactly as a rig's logs would,
//! and only then does the truth come back, for the metrics and the sinks.
//!
//! This module owns the truth: the plant's values of the identified parameters, the
//! true channels (and the chain-relative ones the metrics judge), the lagged truths,
//! the metrics and the bounds, and the oracle marking of every output that depends
//! on a model field the scenario took from the truth.

use anyhow::{Context, Result};
use flexsense_estimators::actuator_identification::Regressor;
use flexsense_estimators::filters::{Differentiator, LowPassBank, LowPassCascade};
use flexsense_estimators::flexible_motion_observer::{FlexibleMotionObserver, Quantity};
use flexsense_estimators::sample::MeasuredSample;
use flexsense_estimators::stiffness_identification::compliance_factor;
use flexsense_sim as sim;

use crate::channels::{
    BodyTrack, Channel, ContactTrack, Phase, PhaseRecord, RunData, Source, TextReport,
};
use crate::estimation::{self, Identified, Progress};
use crate::metrics::{self, Expectation, ParameterResult, SignalResult};
use crate::scenario::convert::{Plan, truth_of_regressor};
use crate::setup::{FILTERED_LABELS, Method};
use crate::truth_channels::{TruthRow, truth_channels_in};

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The main run's series and the reports.
    pub data: RunData,
    /// Identified parameters with their truth.
    pub parameters: Vec<ParameterResult>,
    /// Signal errors.
    pub signals: Vec<SignalResult>,
    /// `[expect]` outcomes.
    pub expectations: Vec<Expectation>,
    /// The offline phases' measured records.
    pub phases: Vec<PhaseRecord>,
    /// The main run's measured record, every sample (phase `run`).
    pub run_record: PhaseRecord,
    /// What could not be identified or run, and what was used instead.
    pub warnings: Vec<String>,
    /// Samples of the main run's estimates (one short of the simulated samples).
    pub samples: usize,
    /// False when the main run was estimated and judged sample by sample
    /// ([`execute_bounded`]): `data` then holds no series, `run_record` no samples, and
    /// `data.reports` no text reports (only a recording shows them, and a recording keeps
    /// the run).
    pub kept: bool,
}

impl Outcome {
    /// True when every bound holds.
    pub fn passed(&self) -> bool {
        self.expectations.iter().all(|e| e.pass)
    }
}

/// The physics engine's scene over a run (rapier engine only): body poses and contact points.
#[derive(Debug, Default)]
struct Scene {
    bodies: Vec<BodyTrack>,
    contacts: ContactTrack,
}

impl Scene {
    /// Appends the poses of sample `k` (after [`sim::Simulator::step`] returned it) and the
    /// contact points of the interval after it.
    fn push(&mut self, s: &sim::Simulator, samples: usize) {
        let Some(poses) = s.bodies() else {
            return;
        };
        if self.bodies.is_empty() {
            self.bodies = poses
                .iter()
                .map(|p| BodyTrack {
                    name: match p.role {
                        sim::BodyRole::Motor => "motor".to_owned(),
                        sim::BodyRole::Mass(i) => format!("mass{i}"),
                        sim::BodyRole::Lever => "lever".to_owned(),
                        sim::BodyRole::Obstacle => "obstacle".to_owned(),
                    },
                    shape: p.shape,
                    translations: Vec::with_capacity(samples),
                    rotations: Vec::with_capacity(samples),
                })
                .collect();
        }
        for (track, p) in self.bodies.iter_mut().zip(poses) {
            track.translations.push(p.translation);
            track.rotations.push(p.rotation);
        }
        let c = s.contacts();
        self.contacts
            .points
            .push(c.iter().map(|c| c.point).collect());
        self.contacts
            .forces
            .push(c.iter().map(|c| c.force).collect());
    }
}

/// A consumer of the main run's truth and measurements while it is simulated (a live
/// recording): called with consecutive chunks of `chunk` samples (the last may be
/// shorter), each as its times and its truth and measured channels.
pub struct Stream<'a> {
    /// Samples per chunk (≥ 1).
    pub chunk: usize,
    /// The consumer.
    pub sink: &'a mut crate::channels::SeriesSink<'a>,
}

/// Samples of a run's channels for a run of `samples` simulated samples: estimates refer
/// to t_{k-1}, so the channels stop one sample short of the record.
fn recorded(samples: usize) -> usize {
    samples.saturating_sub(1)
}

/// The samples of the main run's channels (and of its recording) for `plan`.
pub fn recorded_samples(plan: &Plan) -> usize {
    recorded(plan.run_samples)
}

fn simulate(
    cfg: &sim::SimConfig,
    samples: usize,
    what: &str,
    progress: Progress<'_>,
    mut scene: Option<&mut Scene>,
    mut stream: Option<&mut Stream<'_>>,
) -> Result<sim::Record> {
    let mut s = sim::Simulator::new(cfg.clone())
        .with_context(|| format!("{what}: the simulator refused the configuration"))?;
    let mut record = sim::Record::with_capacity(cfg.chain.len(), samples, cfg.timing.sample_period);
    let chunk = (samples / 100).max(1);
    let streamed_len = recorded(samples);
    let mut streamed = 0;
    for k in 0..samples {
        let sample = s.step();
        diverged(sample, what)?;
        record.push(sample);
        if let Some(scene) = scene.as_deref_mut() {
            scene.push(&s, samples);
        }
        if k % chunk == 0 {
            progress(what, k as f64 / samples as f64);
        }
        if let Some(st) = stream.as_deref_mut() {
            let have = (k + 1).min(streamed_len);
            if have - streamed >= st.chunk.max(1) || (have == streamed_len && have > streamed) {
                let range = streamed..have;
                let mut channels = Vec::new();
                truth_channels_in(&record, &cfg.chain, range.clone(), &mut channels);
                measured_channels_in(
                    &record,
                    cfg.sensors.encoder_dof,
                    range.clone(),
                    &mut channels,
                );
                (st.sink)(&record.time[range], &channels)?;
                streamed = have;
            }
        }
    }
    progress(what, 1.0);
    Ok(record)
}

/// Stop at the first sample whose state or measurement is not finite (sample `k` of a
/// record whose first is the run's sample `first`): the phase, the sample and its time,
/// and what usually causes it.
fn diverged(sample: &sim::Sample, what: &str) -> Result<()> {
    let (m, t) = (&sample.measured, &sample.truth);
    let finite = m.current.is_finite()
        && m.angle.is_finite()
        && m.velocity.is_finite()
        && t.motor_angle.is_finite()
        && t.motor_velocity.is_finite()
        && t.current_command.is_finite()
        && t.angles.iter().all(|a| a.is_finite())
        && t.velocities.iter().all(|v| v.is_finite());
    if finite {
        return Ok(());
    }
    anyhow::bail!(
        "{what}: the simulation diverged at sample {} (t = {:.6} s): the state is no longer finite. \
         Likely causes: an input amplitude far beyond the drive's range, or a plant too stiff or \
         too fast for the sample period (check the input, the stiffness and the current loop)",
        sample.index,
        sample.time
    )
}

/// The measured channels of `range` of a record whose main encoder is on body `encoder`.
fn measured_channels_in(
    r: &sim::Record,
    encoder: usize,
    range: std::ops::Range<usize>,
    out: &mut Vec<Channel>,
) {
    let angle = match encoder {
        0 => "motor.angle".to_owned(),
        i => format!("mass{i}.position"),
    };
    for (quantity, unit, values) in [
        (angle.as_str(), "rad", &r.measured.angle),
        ("motor.velocity", "rad/s", &r.measured.velocity),
        ("motor.current", "A", &r.measured.current),
    ] {
        out.push(Channel {
            quantity: quantity.into(),
            source: Source::Measured,
            unit,
            values: values[range.clone()].to_vec(),
        });
    }
}

/// The drive's measurements of a record.
pub fn measured(r: &sim::Record) -> Vec<MeasuredSample> {
    (0..r.len())
        .map(|k| MeasuredSample {
            current: r.measured.current[k],
            angle: r.measured.angle[k],
            velocity: r.measured.velocity[k],
        })
        .collect()
}

/// The readings of the model's extra sensors in a main-run record, in the model's order.
pub fn model_sensors(plan: &Plan, r: &sim::Record) -> Vec<Vec<f64>> {
    plan.sensor_map
        .iter()
        .map(|&j| r.measured.extra[j].clone())
        .collect()
}

fn phase_record(phase: Phase, r: &sim::Record, sensors: Vec<Vec<f64>>) -> PhaseRecord {
    PhaseRecord {
        phase,
        time: r.time.clone(),
        current: r.measured.current.clone(),
        angle: r.measured.angle.clone(),
        velocity: r.measured.velocity.clone(),
        sensors,
    }
}

/// Execute a plan: simulate each phase, hand the drive's measurements to the estimation
/// stages, then add the truth channels, the truths of the parameters and the metrics.
pub fn execute(plan: &Plan, progress: Progress<'_>) -> Result<Outcome> {
    execute_streaming(plan, progress, None)
}

/// [`execute`] recorded by `recorder` under `name`: a viewer sink gets the main run's
/// truth and measurements while it is simulated ([`execute_streaming`]); the caller
/// finishes the recording.
pub fn execute_recorded(
    plan: &Plan,
    name: &str,
    recorder: Option<&mut crate::recording::Recorder>,
    progress: Progress<'_>,
) -> Result<Outcome> {
    let Some(r) = recorder else {
        return execute(plan, progress);
    };
    r.start(name, plan.setup.sample_period, recorded_samples(plan))?;
    let Some(chunk) = r.chunk() else {
        return execute(plan, progress);
    };
    let mut sink = |t: &[f64], c: &[Channel]| r.stream(t, c);
    let mut stream = Stream {
        chunk,
        sink: &mut sink,
    };
    execute_streaming(plan, progress, Some(&mut stream))
}

/// [`execute`], handing the main run's truth and measurements to `stream` chunk by chunk
/// while it is simulated (a live recording shows the run progress).
pub fn execute_streaming(
    plan: &Plan,
    progress: Progress<'_>,
    stream: Option<&mut Stream<'_>>,
) -> Result<Outcome> {
    let limit = crate::limits::memory_limit();
    if plan.kept_bytes > limit {
        anyhow::bail!(
            "run.duration_s: keeping the main run's {} samples needs about {} with the identification phases, above the memory limit of {}; this command keeps every sample (a recording, --csv, --export-logs, compare): shorten the run, raise --memory-limit, or judge it without keeping it (check, sweep, or run --no-rerun without --csv), in memory independent of its length",
            plan.run_samples,
            crate::limits::gib(plan.kept_bytes),
            crate::limits::gib(limit)
        );
    }
    let setup = &plan.setup;
    let run_cfg = &plan.run;
    let Identification {
        actuator,
        stiffness,
        fullband,
        chain,
        phases,
        mut warnings,
    } = identification_phases(plan, progress)?;
    // Main run.
    let mut scene = Scene::default();
    let record = simulate(
        run_cfg,
        plan.run_samples,
        "main run",
        progress,
        Some(&mut scene),
        stream,
    )?;
    let est = estimation::run_estimators(
        setup,
        &actuator.report,
        &chain,
        &record.time,
        &measured(&record),
        &model_sensors(plan, &record),
        progress,
    )?;
    warnings.extend(chain.warnings.iter().cloned());
    warnings.extend(est.warnings.iter().cloned());
    let identified = Identified {
        actuator,
        stiffness,
        fullband,
        chain,
    };
    let (parameters, reports) = parameters_with_truth(plan, &identified, &est.tuned);

    let len = est.time.len();
    let n = run_cfg.chain.len();
    let mut data = RunData {
        scenario: plan.name.clone(),
        time: est.time.clone(),
        inertias: run_cfg.chain.inertias.clone(),
        motor_inertia: run_cfg.actuator.inertia,
        channels: Vec::new(),
        reports: Vec::new(),
        filtered_for: FILTERED_LABELS.map(str::to_owned).to_vec(),
        oracle_methods: Vec::new(),
        bodies: scene.bodies,
        contacts: scene.contacts,
    };
    for b in &mut data.bodies {
        b.translations.truncate(len);
        b.rotations.truncate(len);
    }
    data.contacts.points.truncate(len);
    data.contacts.forces.truncate(len);
    truth_channels_in(&record, &run_cfg.chain, 0..len, &mut data.channels);
    data.channels.extend(est.channels.iter().cloned());
    for m in data
        .methods()
        .iter()
        .map(|m| m.to_string())
        .collect::<Vec<_>>()
    {
        let fields = setup.model.oracles_for(&m);
        if !fields.is_empty() {
            data.oracle_methods.push((m, fields));
        }
    }

    // References: the truth through the low-pass each estimate carries.
    let q = &est.q;
    let lagged = |stages: LowPassCascade, v: &[f64]| stages.filter(v);
    data.channels.push(Channel {
        quantity: "reflected_torque".into(),
        source: Source::TruthFiltered,
        unit: "N·m",
        values: lagged(
            LowPassCascade::new(vec![q.clone()]),
            &record.truth.reflected_torque[..len],
        ),
    });
    if let Some(c) = data.channel("centroid.deflection", &Source::Truth) {
        let values = lagged(LowPassCascade::new(vec![q.clone()]), &c.values);
        data.channels.push(Channel {
            quantity: "centroid.deflection".into(),
            source: Source::TruthFiltered,
            unit: "rad",
            values,
        });
    }
    if let (true, Some(params), Differentiator::Filtered { .. }) = (
        setup.estimators.has(Method::Paper),
        identified.chain.params.as_ref(),
        est.differentiator,
    ) && let Ok(observer_chain) =
        FlexibleMotionObserver::new(params.clone(), est.differentiator, setup.sample_period)
    {
        let mut refs = Vec::new();
        let (per_mass, note) = lagged_mass_truths(n, &observer_chain);
        warnings.extend(note);
        for (name, qty, unit) in per_mass {
            if let Some(t) = data.channel(&name, &Source::Truth) {
                refs.push(Channel {
                    quantity: name,
                    source: Source::TruthFiltered,
                    unit,
                    values: observer_chain.reference_filter(q, qty).filter(&t.values),
                });
            }
        }
        if let (true, Some(ext)) = (n > 0, data.channel("external_torque", &Source::Truth)) {
            refs.push(Channel {
                quantity: "external_torque".into(),
                source: Source::TruthFiltered,
                unit: "N·m",
                values: observer_chain
                    .reference_filter(q, Quantity::ExternalTorque)
                    .filter(&ext.values),
            });
        }
        data.channels.extend(refs);
    }

    let model = &setup.model;
    let signals = metrics::signal_results(&data, plan.settle(), &|m| model.oracles_for(m));
    let (expectations, reports) = judged(plan, &parameters, &signals, &warnings, reports);
    data.reports = reports;
    Ok(Outcome {
        data,
        parameters,
        signals,
        expectations,
        phases,
        run_record: phase_record(Phase::Run, &record, model_sensors(plan, &record)),
        warnings,
        samples: len,
        kept: true,
    })
}

/// The most differentiator low-passes (after `Q`) a mass's lagged truth (its truth
/// through the lag its paper estimate carries, for the NRMSE vs Q[.]) may pass: past it
/// (from mass 33's deflection rate on) none is computed, and a warning says so.
pub const LAGGED_ORDER_MAX: usize = 64;

/// The per-mass lagged truths of the paper's chain observer (each mass's deflection,
/// twist and deflection rate through the lag its estimate carries, for the NRMSE vs
/// Q[.]): `(quantity, observer quantity, unit)`, those whose lag has at most
/// [`LAGGED_ORDER_MAX`] differentiator stages after `Q` (up to mass 33's deflection and
/// twist), and a note naming the first left out. Mass `i`'s lag has about `2i` stages, so all of them would cost O(n²) per
/// sample; with the cap the lagged truths cost O(n) (the external torque's, `2n`
/// stages, is always kept).
fn lagged_mass_truths(
    n: usize,
    observer_chain: &FlexibleMotionObserver,
) -> (Vec<(String, Quantity, &'static str)>, Option<String>) {
    let mut kept = Vec::new();
    let mut first_left = None;
    for i in 1..=n {
        for (name, qty, unit) in [
            (format!("mass{i}.deflection"), Quantity::Angle(i), "rad"),
            (format!("link{i}.twist"), Quantity::Angle(i), "rad"),
            (
                format!("mass{i}.deflection_rate"),
                Quantity::Velocity(i),
                "rad/s",
            ),
        ] {
            if observer_chain.reference_order(qty) <= LAGGED_ORDER_MAX {
                kept.push((name, qty, unit));
            } else {
                first_left.get_or_insert(name);
            }
        }
    }
    let note = first_left.map(|name| {
        format!(
            "NRMSE vs Q[.]: not computed from {name} on (its lag would pass more than {LAGGED_ORDER_MAX} differentiator low-passes; the mass quantities' lagged truths are kept to O(n) per sample)"
        )
    });
    (kept, note)
}

/// The samples [`execute_bounded`] simulates past an estimate that is not finite, to
/// report a plant that diverges soon after as the cause.
const LOOKAHEAD: usize = 1 << 16;

/// [`execute`] for the commands that keep no series (`check`, `sweep`, `run` without a
/// recording, a CSV or an export): the main run is simulated, estimated and judged
/// sample by sample ([`crate::online`], [`metrics::SignalStream`]), so the memory it
/// takes does not grow with its length; the results are [`execute`]'s. The
/// identification phases keep their records (their fits need them). A main run with a
/// method that needs the whole run ([`crate::online::refusal`]) is kept as [`execute`]
/// keeps it, and a warning says so. A main run whose impacts could not be judged in one
/// pass ([`metrics::ImpulseAccumulator`]: a taller impact after the windows were fixed)
/// is simulated again with its peaks known, still in bounded memory, and a warning says
/// so.
pub fn execute_bounded(plan: &Plan, progress: Progress<'_>) -> Result<Outcome> {
    let setup = &plan.setup;
    if let Some(why) = crate::online::refusal(setup) {
        let mut outcome = execute(plan, progress)?;
        outcome.warnings.push(format!(
            "memory: the main run's {} samples are kept in memory ({why})",
            outcome.samples
        ));
        return Ok(outcome);
    }
    let run_cfg = &plan.run;
    let n = run_cfg.chain.len();
    let Identification {
        actuator,
        stiffness,
        fullband,
        chain,
        phases,
        mut warnings,
    } = identification_phases(plan, progress)?;
    // The main run; a second time, from the start, when the first pass could not judge
    // its impacts (a larger peak came after their windows were fixed): the second pass
    // knows the final peaks, so its windows are exact and summed as they come.
    let model = &setup.model;
    let mut peaks: Option<Vec<Option<f64>>> = None;
    let mut lagged_note = None;
    let (bank, estimates, signals, impulse_notes, filtered_for) = loop {
        let mut bank = crate::online::OnlineEstimators::new(setup, &actuator.report, &chain)?;
        let estimates: Vec<(String, String)> = bank
            .slots()
            .iter()
            .map(|s| (s.quantity.clone(), s.method.clone()))
            .collect();

        // The truth's channels, a row per sample, and the lagged truths.
        let truth_of = TruthRow::new(&run_cfg.chain);
        let truths: Vec<String> = truth_of.names().into_iter().map(|(q, _)| q).collect();
        let truth_index = |q: &str| truths.iter().position(|t| t == q);
        let q = bank.q.clone();
        // (name, truth index, how many differentiator low-passes after Q).
        let mut lagged: Vec<(String, usize, usize)> = Vec::new();
        if let Some(t) = truth_index("reflected_torque") {
            lagged.push(("reflected_torque".into(), t, 0));
        }
        let mut stage = None;
        if let (true, Some(params), Differentiator::Filtered { .. }) = (
            setup.estimators.has(Method::Paper),
            chain.params.as_ref(),
            setup.estimators.differentiator,
        ) && let Ok(observer_chain) = FlexibleMotionObserver::new(
            params.clone(),
            setup.estimators.differentiator,
            setup.sample_period,
        ) {
            let (per_mass, note) = lagged_mass_truths(n, &observer_chain);
            lagged_note = note;
            for (name, qty, _) in per_mass {
                if let Some(t) = truth_index(&name) {
                    lagged.push((name, t, observer_chain.reference_order(qty)));
                }
            }
            if let (true, Some(t)) = (n > 0, truth_index("external_torque")) {
                lagged.push((
                    "external_torque".into(),
                    t,
                    observer_chain.reference_order(Quantity::ExternalTorque),
                ));
            }
            stage = Some(observer_chain.reference_stage());
        }
        let orders: Vec<usize> = lagged.iter().map(|l| l.2).collect();
        let mut lagged_bank = LowPassBank::new(&q, stage.as_ref().unwrap_or(&q), &orders);
        let mut lagged_in = vec![0.0; lagged.len()];
        let lagged_names: Vec<String> = lagged.iter().map(|l| l.0.clone()).collect();
        let filtered_for = FILTERED_LABELS.map(str::to_owned).to_vec();
        let stream = metrics::SignalStream::new(
            &estimates,
            &truths,
            &lagged_names,
            &filtered_for,
            plan.settle(),
            setup.sample_period,
        );
        let mut stream = match &peaks {
            Some(p) => stream.with_impulse_peaks(p),
            None => stream,
        };

        // The main run, a sample at a time: estimates at t_{k-1} pair with the truth of k-1.
        let what = if peaks.is_some() {
            "main run (again, for its impacts)"
        } else {
            "main run"
        };
        let mut s = sim::Simulator::new((**run_cfg).clone())
            .with_context(|| format!("{what}: the simulator refused the configuration"))?;
        let total = plan.run_samples;
        // The truth of the sample before (its time and row): estimates at t_{k-1} pair
        // with it.
        let mut truth_row = vec![0.0; truths.len()];
        let mut previous_row = vec![0.0; truths.len()];
        let mut previous_time = f64::NAN;
        let mut lagged_row = vec![0.0; lagged.len()];
        let mut extra = vec![0.0; plan.sensor_map.len()];
        let every = (total / 100).max(1);
        // The next sample that reports progress (a comparison per sample, not a division).
        let mut report_at = 0;
        for k in 0..total {
            if k == report_at {
                progress(what, k as f64 / total as f64);
                report_at += every;
            }
            let sample = s.step();
            diverged(sample, what)?;
            let measured = MeasuredSample {
                current: sample.measured.current,
                angle: sample.measured.angle,
                velocity: sample.measured.velocity,
            };
            for (x, &j) in extra.iter_mut().zip(&plan.sensor_map) {
                *x = sample.extra[j];
            }
            let time = sample.time;
            truth_of.fill(&sample.truth, &mut truth_row);
            if let Some(row) = bank.step(&measured, &extra) {
                anyhow::ensure!(k > 0, "main run: an estimate before the first sample");
                if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                    // A plant that diverges soon after is the cause (the batch path,
                    // which simulates first, reports it): look ahead for it.
                    for _ in k + 1..total.min(k + LOOKAHEAD) {
                        diverged(s.step(), what)?;
                    }
                    let slot = &bank.slots()[j];
                    return Err(estimation::not_finite(
                        &slot.method,
                        &slot.quantity,
                        k - 1,
                        previous_time,
                    ));
                }
                for ((_, t, _), x) in lagged.iter().zip(lagged_in.iter_mut()) {
                    *x = previous_row[*t];
                }
                lagged_bank.step(&lagged_in, &mut lagged_row);
                stream.push(previous_time, row, &previous_row, &lagged_row);
            }
            std::mem::swap(&mut truth_row, &mut previous_row);
            previous_time = time;
        }

        progress(what, 1.0);
        let (signals, notes) = stream.finish(&|m| model.oracles_for(m));
        if peaks.is_none() && stream.impacts_need_peaks() {
            peaks = Some(stream.impulse_peaks());
            continue;
        }
        break (bank, estimates, signals, notes, filtered_for);
    };
    if peaks.is_some() {
        warnings.push(if impulse_notes.is_empty() {
            "memory: the main run was simulated twice: its impacts were judged on a second pass that knew their peaks (a taller impact came after the first pass had fixed its windows)".to_owned()
        } else {
            "memory: the main run was simulated twice for its impacts, and the second pass could not judge them either".to_owned()
        });
    }
    warnings.extend(chain.warnings.iter().cloned());
    warnings.extend(bank.warnings.iter().cloned());
    warnings.extend(lagged_note);
    warnings.extend(impulse_notes);
    let identified = Identified {
        actuator,
        stiffness,
        fullband,
        chain,
    };
    // No sink of a bounded run reads the text reports (the run summary, the scorecard):
    // not rendered, they cost a sweep's short runs a fifth of their setup.
    let (parameters, _) = parameters_with_truth(plan, &identified, &bank.tuned);
    let expectations = metrics::check(&plan.expect, &parameters, &signals);
    let mut oracle_methods: Vec<(String, Vec<String>)> = Vec::new();
    for (_, m) in &estimates {
        let fields = model.oracles_for(m);
        if !fields.is_empty() && !oracle_methods.iter().any(|(o, _)| o == m) {
            oracle_methods.push((m.clone(), fields));
        }
    }
    Ok(Outcome {
        data: RunData {
            scenario: plan.name.clone(),
            time: Vec::new(),
            inertias: run_cfg.chain.inertias.clone(),
            motor_inertia: run_cfg.actuator.inertia,
            channels: Vec::new(),
            reports: Vec::new(),
            filtered_for,
            oracle_methods,
            bodies: Vec::new(),
            contacts: ContactTrack::default(),
        },
        parameters,
        signals,
        expectations,
        phases,
        run_record: PhaseRecord::empty(Phase::Run),
        warnings,
        samples: recorded(plan.run_samples),
        kept: false,
    })
}

/// The identified parameters with the plant's values and their oracle marks, and the
/// identification reports.
fn parameters_with_truth(
    plan: &Plan,
    identified: &Identified,
    tuned: &[ParameterResult],
) -> (Vec<ParameterResult>, Vec<TextReport>) {
    let setup = &plan.setup;
    let run_cfg = &plan.run;
    let (mut parameters, reports) =
        estimation::identification_results(identified, tuned, &setup.model);
    let truth = PlantTruth {
        actuator: &run_cfg.actuator,
        nominal: &run_cfg.nominal,
        chain: &run_cfg.chain.referred(),
    };
    for p in &mut parameters {
        p.set_truth(truth.of(&p.name, setup.model.basis_coulomb_scale()));
        p.oracle = setup.model.oracles_for(&p.method);
    }
    (parameters, reports)
}

/// The bounds' outcomes, and the reports with the run summary and the scorecard.
fn judged(
    plan: &Plan,
    parameters: &[ParameterResult],
    signals: &[SignalResult],
    warnings: &[String],
    mut reports: Vec<TextReport>,
) -> (Vec<Expectation>, Vec<TextReport>) {
    let expectations = metrics::check(&plan.expect, parameters, signals);
    reports.push(TextReport {
        title: "Run summary".into(),
        markdown: summary_markdown(plan, parameters, signals, &expectations, warnings),
    });
    // The scorecard first: the report the default layout opens on.
    reports.insert(
        0,
        TextReport {
            title: crate::report::SCORECARD.into(),
            markdown: crate::report::scorecard(parameters, signals),
        },
    );
    (expectations, reports)
}

/// A time, s, to 9 significant digits and without a float's noise (0.9999, not
/// 0.9999000000000001).
fn seconds(t: f64) -> String {
    let s = format!("{t:.9}");
    s.trim_end_matches('0').trim_end_matches('.').to_owned()
}

/// A sampled signal (a CSV file) that ends before its phase does: its last value is
/// held from there to the end, which a file cut short would not mean.
fn held_samples_notes(plan: &Plan) -> Vec<String> {
    let dt = plan.run.timing.sample_period;
    let mut phases: Vec<(&str, &sim::SimConfig, usize)> = Vec::new();
    if let Some(p) = &plan.actuator_sim {
        phases.push(("identification.actuator", &p.sim, p.samples));
    }
    if let Some(p) = &plan.chain_sim {
        phases.push(("identification.chain", &p.sim, p.samples));
    }
    phases.push(("run", &plan.run, plan.run_samples));
    let mut notes = Vec::new();
    for (phase, cfg, samples) in phases {
        // The last sample's time: a file that reaches it holds nothing.
        let last = samples.saturating_sub(1) as f64 * dt;
        let signals = std::iter::once(("input".to_owned(), &cfg.input)).chain(
            cfg.external
                .iter()
                .enumerate()
                .filter_map(|(i, e)| match e {
                    sim::ExternalTorque::Signal { signal, .. } => {
                        Some((format!("external_torques[{i}].signal"), signal))
                    }
                    sim::ExternalTorque::ContactStop(_) => None,
                }),
        );
        for (field, signal) in signals {
            if let Some((end, until)) = signal
                .samples_end()
                .filter(|&(end, _)| end < last - 0.5 * dt)
            {
                let held = match until.filter(|&u| u < last) {
                    Some(u) => format!(
                        "for {:.4} s, to its window's end at {} s",
                        u - end,
                        seconds(u)
                    ),
                    None => format!("for the remaining {:.4} s", last - end),
                };
                notes.push(format!(
                    "{phase}.{field}: its samples end at {} s, before the phase's last sample at {} s: the last value is held {held}",
                    seconds(end),
                    seconds(last),
                ));
            }
        }
    }
    notes
}

/// A warning when the main run's external torque acts on a mass where a chain method
/// does not put it (the paper's chain: always the last mass; the Kalman methods: their
/// `external_mass`, by default the last): their mass and torque estimates then carry the
/// chain's response between the two masses, and the filter's σ does not know it.
fn torque_location_note(plan: &Plan) -> Option<String> {
    use crate::setup::Method;
    let n = plan.run.chain.len();
    let settings = &plan.setup.estimators;
    if n == 0 || plan.setup.model.masses() == 0 {
        return None;
    }
    let mut masses: Vec<usize> = plan
        .run
        .external
        .iter()
        .map(|e| match e {
            sim::ExternalTorque::Signal { mass, .. } => *mass,
            sim::ExternalTorque::ContactStop(c) => c.mass.unwrap_or(n),
        })
        .collect();
    masses.sort_unstable();
    masses.dedup();
    let kalman = plan.setup.external_mass();
    let mut off = Vec::new();
    if settings.has(Method::Paper) && masses.iter().any(|m| *m != n) {
        off.push(format!("the paper's chain on mass {n}, the last"));
    }
    if (settings.has(Method::Kalman) || settings.has(Method::KalmanRts))
        && masses.iter().any(|m| *m != kalman)
    {
        off.push(format!(
            "the Kalman methods on mass {kalman} ([estimators.kalman] external_mass, by default the last)"
        ));
    }
    (!off.is_empty()).then(|| {
        let list: Vec<String> = masses.iter().map(usize::to_string).collect();
        format!(
            "the run's external torque acts on mass {}, and the estimators put it elsewhere: {}; their deflections and torques then carry the chain's response between the masses (measured on a 3-mass chain with the torque on mass 1: 195-277 % NRMSE on the deflections of masses 2 and 3, under a Kalman σ that covers 3 % of the errors); set external_mass where the rig's load acts",
            list.join(", "),
            off.join("; ")
        )
    })
}

/// A contact stop whose contact lasts fewer than [`CONTACT_SAMPLES`] samples: its truth
/// torque (the stop's torque at each sample instant, as every truth is) then misses
/// most of each impact, reading 0 between them, and no estimate can be judged on it.
/// The contact time is the mass alone on the stop's spring, `π √(J / k)` (the chain's
/// springs are softer; gears refer `J` and `k` alike).
fn contact_speed_notes(plan: &Plan) -> Vec<String> {
    let chain = &plan.run.chain;
    let dt = plan.run.timing.sample_period;
    plan.run
        .external
        .iter()
        .enumerate()
        .filter_map(|(j, e)| match e {
            sim::ExternalTorque::ContactStop(c) => {
                let mass = c.mass.unwrap_or(chain.inertias.len());
                let inertia = *chain.inertias.get(mass.checked_sub(1)?)?;
                let contact = std::f64::consts::PI * (inertia / c.stiffness).sqrt();
                (contact < CONTACT_SAMPLES * dt).then(|| {
                    format!(
                        "run.external_torques[{j}].contact: a contact lasts about {contact:.3e} s (π√(J/k), mass {mass}), under {CONTACT_SAMPLES} samples of {dt} s: its truth torque, the stop's torque at each sample instant, misses most of every impact (it reads 0 between them), so the errors against it (NRMSE, impulse errors) say little; lower contact.stiffness_nm_per_rad below {:.3e} N·m/rad or shorten plant.timing.sample_period_s below {:.3e} s",
                        inertia * (std::f64::consts::PI / (CONTACT_SAMPLES * dt)).powi(2),
                        contact / CONTACT_SAMPLES
                    )
                })
            }
            _ => None,
        })
        .collect()
}

/// The samples a contact stop's contact must last for its truth to show it.
const CONTACT_SAMPLES: f64 = 4.0;

/// What the identification phases found, with their records and warnings.
struct Identification {
    actuator: estimation::ActuatorModel,
    stiffness: Option<estimation::StiffnessFit>,
    fullband: Option<flexsense_estimators::fullband_identification::FullbandReport>,
    chain: estimation::ChainChoice,
    phases: Vec<PhaseRecord>,
    warnings: Vec<String>,
}

/// Phases 1, 2 and 2b, and the chain the main run's estimators use.
fn identification_phases(plan: &Plan, progress: Progress<'_>) -> Result<Identification> {
    let setup = &plan.setup;
    let mut phases = Vec::new();

    // An identification phase simulated (when measured), its record kept.
    let mut phase = |sim: &Option<crate::scenario::convert::PhaseSim>,
                     which: Phase,
                     what: &str|
     -> Result<Option<Vec<MeasuredSample>>> {
        let Some(p) = sim else {
            return Ok(None);
        };
        let record = simulate(&p.sim, p.samples, what, progress, None, None)?;
        phases.push(phase_record(which, &record, Vec::new()));
        Ok(Some(measured(&record)))
    };
    // Phase 1: the unloaded actuator.
    let unloaded = phase(
        &plan.actuator_sim,
        Phase::Actuator,
        "actuator identification",
    )?;
    let actuator = estimation::identify_actuator(setup, unloaded.as_deref())?;
    // Phase 2: stiffness, damping and the total inertia in the rigid band.
    let rigid = phase(&plan.chain_sim, Phase::Chain, "stiffness identification")?;
    let mut warnings = Vec::new();
    if let Some((_, why)) = &actuator.rejected {
        warnings.push(why.clone());
    }
    warnings.extend(actuator.doubt.clone());
    warnings.extend(torque_location_note(plan));
    warnings.extend(contact_speed_notes(plan));
    warnings.extend(held_samples_notes(plan));
    // A fit that fails is a phase that identified nothing: say so, and go on with the
    // fallbacks (estimation::choose_chain).
    let stiffness = match estimation::identify_chain(setup, &actuator.report, rigid.as_deref()) {
        Ok(s) => s,
        Err(e) => {
            warnings.push(format!("{e:#}"));
            None
        }
    };

    // Phase 2b: the full-band fit, designed from what phases 1 and 2 found.
    let fullband = match (&setup.fullband, &plan.fullband_sim) {
        (Some(fb), Some(cfg)) => {
            match fullband_phase(
                setup,
                fb,
                cfg,
                &actuator.report,
                stiffness.as_ref(),
                progress,
            ) {
                Ok((record, fit)) => {
                    phases.push(phase_record(Phase::Fullband, &record, Vec::new()));
                    Some(fit)
                }
                Err(e) => {
                    warnings.push(format!("{e:#}; the full-band values are not available"));
                    None
                }
            }
        }
        _ => None,
    };
    let chain = estimation::choose_chain(
        setup,
        &actuator.report,
        stiffness.as_ref(),
        fullband.as_ref(),
    );

    Ok(Identification {
        actuator,
        stiffness,
        fullband,
        chain,
        phases,
        warnings,
    })
}

/// Phase 2b: guess, design, simulate and fit (any failure is the phase's, reported as a
/// warning by the caller).
fn fullband_phase(
    setup: &crate::setup::Setup,
    fb: &crate::setup::FullbandSetup,
    cfg: &sim::SimConfig,
    actuator: &flexsense_estimators::actuator_identification::ActuatorReport,
    stiffness: Option<&estimation::StiffnessFit>,
    progress: Progress<'_>,
) -> Result<(
    sim::Record,
    flexsense_estimators::fullband_identification::FullbandReport,
)> {
    let guess = estimation::fullband_guess(setup, fb, actuator, stiffness)
        .map_err(|e| anyhow::anyhow!("identification.fullband.guess: {e}"))?;
    let exc = estimation::design_fullband(setup, fb, actuator, &guess)?;
    let mut cfg = cfg.clone();
    cfg.input = sim::Signal::SumOfSines(
        exc.lines
            .iter()
            .zip(&exc.phases)
            .map(|(&frequency, &phase)| sim::signal::Sine {
                amplitude: exc.amplitude,
                frequency,
                phase,
            })
            .collect(),
    );
    let record = simulate(
        &cfg,
        fb.samples(setup.sample_period),
        "full-band identification",
        progress,
        None,
        None,
    )?;
    let fit = estimation::fit_fullband(setup, fb, actuator, &guess, &exc, &measured(&record))?;
    Ok((record, fit))
}

/// The plant's values of the identified parameters (its chain referred to the motor,
/// as the model's).
struct PlantTruth<'a> {
    actuator: &'a sim::Actuator,
    nominal: &'a sim::NominalActuator,
    chain: &'a sim::Chain,
}

impl PlantTruth<'_> {
    /// The true value of the parameter row `name` (`None` where the plant has none).
    fn of(&self, name: &str, coulomb_scale: f64) -> Option<f64> {
        let k: Vec<f64> = self.chain.links.iter().map(|l| l.stiffness).collect();
        let b: Vec<f64> = self.chain.links.iter().map(|l| l.damping).collect();
        let link = |prefix: &str| -> Option<usize> {
            let rest = name.strip_prefix(prefix)?;
            if rest.is_empty() {
                Some(0)
            } else {
                rest.parse::<usize>()
                    .ok()
                    .filter(|i| *i >= 1)
                    .map(|i| i - 1)
            }
        };
        match name {
            "rotor_inertia" => Some(self.actuator.inertia),
            "torque_constant" => Some(self.actuator.torque_constant),
            "total_inertia" => Some(self.chain.inertias.iter().sum()),
            "torque_frequency" => None,
            "centroid_stiffness" => {
                let ratios: Vec<f64> = k.iter().map(|x| x / k[0]).collect();
                let c = compliance_factor(&self.chain.inertias, &ratios).ok()?;
                k.first().map(|k| k / c)
            }
            _ => {
                if let Some(i) = link("stiffness") {
                    return k.get(i).copied();
                }
                if let Some(i) = link("damping") {
                    return b.get(i).copied();
                }
                if let Some(i) = name
                    .strip_prefix("inertia")
                    .and_then(|r| r.parse::<usize>().ok())
                    .filter(|i| *i >= 1)
                {
                    return self.chain.inertias.get(i - 1).copied();
                }
                Regressor::from_key(name, coulomb_scale)
                    .map(|r| truth_of_regressor(r, self.actuator, self.nominal))
            }
        }
    }
}

fn summary_markdown(
    plan: &Plan,
    params: &[ParameterResult],
    signals: &[SignalResult],
    expect: &[Expectation],
    warnings: &[String],
) -> String {
    let mut s = format!("# {}\n\n{}\n\n", plan.name, plan.description);
    let oracles = &plan.setup.model.oracles;
    if !oracles.is_empty() {
        s.push_str(&format!(
            "**Oracle run**: the estimators were given the simulator's truth for {}. Rows marked * depend on it.\n\n",
            oracles
                .iter()
                .map(|o| format!("`{}`", o.field))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    for w in warnings {
        s.push_str(&format!("Warning: {w}\n\n"));
    }
    // The console's tables, as markdown: the same columns in the same order.
    if !params.is_empty() {
        s.push_str(&crate::report::parameter_rows(params).to_markdown());
        s.push('\n');
    }
    s.push_str(&crate::report::signal_rows(signals).to_markdown());
    if !expect.is_empty() {
        s.push('\n');
        s.push_str(&crate::report::expectation_rows(expect).to_markdown());
    }
    s
}
