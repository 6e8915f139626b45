//! The [`Simulator`]: validated configuration, engine, signals and sensors,
//! producing the [`Sample`] stream.

use crate::config::{EngineChoice, ExternalTorque, SimConfig, validate_parameters};
use crate::config::{RapierSettings, validate_rapier};
use crate::engine::{
    AUTO_LAMBDA_H, BodyPose, ContactPoint, EXACT_MAX_MASSES, Engine, EngineKind, ExactEngine,
    choose_substeps, fastest_rate, substepped,
};
use crate::error::SimError;
use crate::exponential_engine::{
    EXPONENTIAL_LAMBDA_H, exponential, nonlinear_rate, taylor_applies,
};
use crate::modal::{Modes, modal_analysis};
use crate::plant::{Plant, TruthFn};
use crate::record::Record;
use crate::sample::{Sample, Truth};
use crate::sensors::{ExtraSensorModel, SensorModel};
use crate::signal::SignalGenerator;

/// The plant simulator: yields one [`Sample`] per control period.
///
/// See [`crate::sample`] for the timing convention: [`Simulator::step`]
/// returns sample `k` (state at `t_k`, command `u_k`) and then integrates the
/// plant to `t_{k+1}` with `u_k` and the signal torques held.
#[derive(Debug)]
pub struct Simulator {
    config: SimConfig,
    plant: Plant,
    /// [`Plant::truth_of`], sized for this chain ([`Plant::truth_fn`]).
    truth: TruthFn,
    engine: Box<dyn Engine>,
    input: SignalGenerator,
    /// (degree of freedom, generator) of each signal torque.
    externals: Vec<(usize, SignalGenerator)>,
    sensors: SensorModel,
    extra_sensors: ExtraSensorModel,
    modes: Modes,
    fastest_rate: f64,
    initial_state: Vec<f64>,
    state: Vec<f64>,
    /// Held signal torque per degree of freedom (index 0, the motor, stays 0), physical N·m.
    ext: Vec<f64>,
    /// The same referred to the motor side (`τ / G_i`), what the engines take (geared chains).
    ext_referred: Vec<f64>,
    /// Engine-environment torques of the sample, referred (engines with an environment).
    env: Vec<f64>,
    /// Signal plus engine-environment torques of the sample (engines with an environment).
    ext_truth: Vec<f64>,
    /// The state at `t_k`, kept while an engine with an environment advances.
    previous: Vec<f64>,
    sample: Sample,
    index: u64,
}

impl Simulator {
    /// Validates `config` and builds the simulator. Errors name the offending field.
    ///
    /// Cost: a modal analysis and (for the substepped engine) an eigenvalue
    /// problem of the linearised plant, both O(n³) once; for the exact engine a
    /// matrix exponential of size `2n + 3`.
    pub fn new(config: SimConfig) -> Result<Self, SimError> {
        validate_parameters(&config)?;
        let dt = config.timing.sample_period;
        let input = config
            .input
            .generator(dt)
            .map_err(|source| SimError::Signal {
                field: "input".into(),
                source,
            })?;
        let mut externals = Vec::new();
        for (e, ext) in config.external.iter().enumerate() {
            if let ExternalTorque::Signal { mass, signal } = ext {
                let g = signal.generator(dt).map_err(|source| SimError::Signal {
                    field: format!("external[{e}].signal"),
                    source,
                })?;
                externals.push((*mass, g));
            }
        }
        let sensors = SensorModel::new(&config.sensors, dt)?;
        let extra_sensors = ExtraSensorModel::new(&config.extra_sensors, config.sensors.seed);
        let plant = Plant::new(&config);
        let n = plant.n;
        let modes = modal_analysis(config.actuator.inertia, &config.chain);
        let rate = fastest_rate(&plant);
        let choice = match config.engine {
            EngineChoice::Auto if n <= EXACT_MAX_MASSES && config.is_linear() => {
                EngineChoice::Exact
            }
            // Where RK4 would take one substep per sample, the exponential engine's Taylor
            // path takes it too, for about the cost of the linear step (crate README).
            EngineChoice::Auto
                if n <= EXACT_MAX_MASSES
                    && config.timing.substeps == crate::params::Substeps::Auto
                    && taylor_applies(&plant)
                    && rate * dt <= AUTO_LAMBDA_H =>
            {
                EngineChoice::Exponential
            }
            EngineChoice::Auto => EngineChoice::Substepped,
            other => other,
        };
        let signal_dofs = || {
            let mut dofs: Vec<usize> = externals.iter().map(|(m, _)| *m).collect();
            dofs.sort_unstable();
            dofs.dedup();
            dofs
        };
        let engine: Box<dyn Engine> = match choice {
            EngineChoice::Rapier(settings) => rapier_engine(&plant, dt, rate, settings)?,
            EngineChoice::Exact => Box::new(ExactEngine::new(&plant, dt, signal_dofs())),
            EngineChoice::Exponential => {
                let s = choose_substeps(
                    nonlinear_rate(&plant),
                    dt,
                    config.timing.substeps,
                    EXPONENTIAL_LAMBDA_H,
                )?;
                let adaptive = config.timing.substeps == crate::params::Substeps::Auto;
                exponential(plant.clone(), dt, s, adaptive, signal_dofs())
            }
            EngineChoice::Substepped | EngineChoice::Auto => {
                let s = choose_substeps(rate, dt, config.timing.substeps, AUTO_LAMBDA_H)?;
                substepped(plant.clone(), dt, s)
            }
        };

        let nd = plant.dofs();
        let plant_state_len = plant.state_len();
        let mut initial_state = vec![0.0; plant.state_len()];
        let init = &config.initial;
        initial_state[0] = init.motor_angle;
        initial_state[nd] = init.motor_velocity;
        // Physical initial angles and velocities, referred: θ'_i = G_i θ_i.
        if !init.angles.is_empty() {
            initial_state[1..nd].copy_from_slice(&init.angles);
        }
        if !init.velocities.is_empty() {
            initial_state[nd + 1..2 * nd].copy_from_slice(&init.velocities);
        }
        if plant.geared {
            for j in 1..nd {
                initial_state[j] *= plant.ratios[j];
                initial_state[nd + j] *= plant.ratios[j];
            }
        }
        initial_state[2 * nd] = init.current;

        let truth = Truth::zeroed(n);
        let mut sim = Self {
            config,
            truth: plant.truth_fn(),
            plant,
            engine,
            input,
            externals,
            sample: Sample {
                truth,
                extra: vec![0.0; extra_sensors.len()],
                ..Sample::default()
            },
            sensors,
            extra_sensors,
            modes,
            fastest_rate: rate,
            state: initial_state.clone(),
            initial_state,
            ext: vec![0.0; nd],
            ext_referred: vec![0.0; nd],
            env: vec![0.0; nd],
            ext_truth: vec![0.0; nd],
            previous: vec![0.0; plant_state_len],
            index: 0,
        };
        sim.engine.reset(&sim.state);
        Ok(sim)
    }

    /// Returns sample `k` (truth at `t_k`, measurement at `t_k`, command `u_k`),
    /// then integrates the plant to `t_{k+1}`. Allocates nothing.
    pub fn step(&mut self) -> &Sample {
        let u = self.input.next();
        self.ext.fill(0.0);
        for (dof, g) in &mut self.externals {
            self.ext[*dof] += g.next();
        }
        let nd = self.plant.dofs();
        if self.plant.current_loop.is_none() {
            self.state[2 * nd] = u;
        }
        // The engines integrate the referred chain: signal torques τ / G_i.
        let geared = self.plant.geared;
        if geared {
            for (j, (r, e)) in self.ext_referred.iter_mut().zip(&self.ext).enumerate() {
                *r = e / self.plant.ratios[j];
            }
        }
        let ext = if geared {
            &self.ext_referred
        } else {
            &self.ext
        };
        // The actuator's nonlinear terms at t_k, once for the truth and the engine.
        let start = self.plant.sample_start(&self.state);
        if self.engine.has_environment() {
            // The environment's torque over [t_k, t_{k+1}) is known only once the engine has
            // advanced: advance first, then fill the truth at t_k with it (like a held signal).
            self.previous.copy_from_slice(&self.state);
            self.engine.advance(&mut self.state, u, ext, &start);
            self.ext_truth.copy_from_slice(&self.ext);
            if geared {
                // Referred environment torques, back to each body's own units.
                self.env.fill(0.0);
                self.engine.environment_torques(&mut self.env);
                for (j, (t, e)) in self.ext_truth.iter_mut().zip(&self.env).enumerate() {
                    *t += self.plant.ratios[j] * e;
                }
            } else {
                self.engine.environment_torques(&mut self.ext_truth);
            }
            (self.truth)(
                &self.plant,
                &self.previous,
                u,
                &self.ext_truth,
                &start,
                &mut self.sample.truth,
            );
        } else {
            (self.truth)(
                &self.plant,
                &self.state,
                u,
                &self.ext,
                &start,
                &mut self.sample.truth,
            );
            self.engine.advance(&mut self.state, u, ext, &start);
        }
        let t = &self.sample.truth;
        let (angle, velocity) = match self.config.sensors.encoder_dof {
            0 => (t.motor_angle, t.motor_velocity),
            d => (t.angles[d - 1], t.velocities[d - 1]),
        };
        self.sample.measured = self.sensors.measure(angle, velocity, t.current);
        self.extra_sensors.measure(t, &mut self.sample.extra);
        self.sample.index = self.index;
        self.sample.time = self.index as f64 * self.config.timing.sample_period;
        self.index += 1;
        &self.sample
    }

    /// Runs `samples` consecutive steps and returns them as a [`Record`].
    pub fn run(&mut self, samples: usize) -> Record {
        let mut record =
            Record::with_capacity(self.plant.n, samples, self.config.timing.sample_period);
        record.measured.extra = (0..self.extra_sensors.len())
            .map(|_| Vec::with_capacity(samples))
            .collect();
        for _ in 0..samples {
            self.step();
            record.push(&self.sample);
        }
        record
    }

    /// Back to `t = 0`: initial state, signals and sensors restarted (bit-identical rerun).
    pub fn reset(&mut self) {
        self.state.copy_from_slice(&self.initial_state);
        self.input.reset();
        for (_, g) in &mut self.externals {
            g.reset();
        }
        self.sensors.reset();
        self.extra_sensors.reset();
        self.engine.reset(&self.state);
        self.index = 0;
    }

    /// The modes of the chain driven by the free true motor (see [`modal_analysis`]: the
    /// chain referred to the motor side, ground terms included; physical frequencies).
    pub fn modes(&self) -> &Modes {
        &self.modes
    }

    /// The configuration the simulator was built from.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The engine in use (exact, or substepped with its substep count).
    pub fn engine_kind(&self) -> EngineKind {
        self.engine.kind()
    }

    /// Fastest eigenvalue magnitude `|λ|` (rad/s) of the plant linearised with
    /// its nonlinear terms at their stiffest; it sets the automatic substeps.
    pub fn fastest_rate(&self) -> f64 {
        self.fastest_rate
    }

    /// Index `k` of the sample the next [`step`](Self::step) returns.
    pub fn index(&self) -> u64 {
        self.index
    }

    /// The last sample returned by [`step`](Self::step) (default before the first step).
    pub fn sample(&self) -> &Sample {
        &self.sample
    }

    /// The world poses of the rapier engine's bodies (motor and mass disks, lever,
    /// obstacle) at the instant of the last sample returned by [`step`](Self::step)
    /// (after [`new`](Self::new) or [`reset`](Self::reset): at `t = 0`); `None` for the
    /// engines without bodies.
    pub fn bodies(&self) -> Option<&[BodyPose]> {
        let b = self.engine.bodies();
        (!b.is_empty()).then_some(b)
    }

    /// The contact points of the rapier engine's lever and obstacle during the interval
    /// after the last sample (empty when not touching or for other engines).
    pub fn contacts(&self) -> &[ContactPoint] {
        self.engine.contacts()
    }
}

/// Builds the rapier engine, or the error that refuses the configuration.
#[cfg(feature = "rapier")]
fn rapier_engine(
    plant: &Plant,
    dt: f64,
    rate: f64,
    settings: RapierSettings,
) -> Result<Box<dyn Engine>, SimError> {
    validate_rapier(plant, dt, rate, &settings)?;
    Ok(Box::new(crate::rapier_engine::RapierEngine::new(
        plant.clone(),
        dt,
        settings,
    )))
}

/// Without the `rapier` feature the choice is refused.
#[cfg(not(feature = "rapier"))]
fn rapier_engine(
    plant: &Plant,
    dt: f64,
    rate: f64,
    settings: RapierSettings,
) -> Result<Box<dyn Engine>, SimError> {
    validate_rapier(plant, dt, rate, &settings)?;
    Err(SimError::Invalid {
        field: "engine".into(),
        reason: "flexsense-sim was built without its `rapier` feature".into(),
    })
}
