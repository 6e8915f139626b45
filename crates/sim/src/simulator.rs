//! The [`Simulator`]: validated configuration, engine, signals and sensors,
//! producing the [`Sample`] stream.

use crate::config::{EngineChoice, ExternalTorque, SimConfig, validate_parameters};
use crate::engine::{
    EXACT_MAX_MASSES, Engine, EngineKind, ExactEngine, SubsteppedEngine, choose_substeps,
    fastest_rate,
};
use crate::error::SimError;
use crate::modal::{Modes, modal_analysis};
use crate::plant::Plant;
use crate::record::Record;
use crate::sample::{Sample, Truth};
use crate::sensors::SensorModel;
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
    engine: Box<dyn Engine>,
    input: SignalGenerator,
    /// (degree of freedom, generator) of each signal torque.
    externals: Vec<(usize, SignalGenerator)>,
    sensors: SensorModel,
    modes: Modes,
    fastest_rate: f64,
    initial_state: Vec<f64>,
    state: Vec<f64>,
    /// Held signal torque per degree of freedom (index 0, the motor, stays 0).
    ext: Vec<f64>,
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
        let plant = Plant::new(&config);
        let n = plant.n;
        let modes = modal_analysis(config.actuator.inertia, &config.chain);
        let exact = match config.engine {
            EngineChoice::Exact => true,
            EngineChoice::Substepped => false,
            EngineChoice::Auto => config.is_linear() && n <= EXACT_MAX_MASSES,
        };
        let rate = fastest_rate(&plant);
        let engine: Box<dyn Engine> = if exact {
            let mut dofs: Vec<usize> = externals.iter().map(|(m, _)| *m).collect();
            dofs.sort_unstable();
            dofs.dedup();
            Box::new(ExactEngine::new(&plant, dt, dofs))
        } else {
            let s = choose_substeps(rate, dt, config.timing.substeps)?;
            Box::new(SubsteppedEngine::new(plant.clone(), dt, s))
        };

        let nd = plant.dofs();
        let mut initial_state = vec![0.0; plant.state_len()];
        let init = &config.initial;
        initial_state[0] = init.motor_angle;
        initial_state[nd] = init.motor_velocity;
        if !init.angles.is_empty() {
            initial_state[1..nd].copy_from_slice(&init.angles);
        }
        if !init.velocities.is_empty() {
            initial_state[nd + 1..2 * nd].copy_from_slice(&init.velocities);
        }
        initial_state[2 * nd] = init.current;

        let truth = Truth {
            angles: vec![0.0; n],
            velocities: vec![0.0; n],
            accelerations: vec![0.0; n],
            link_torques: vec![0.0; n],
            external_torques: vec![0.0; n],
            ..Truth::default()
        };
        let mut sim = Self {
            config,
            plant,
            engine,
            input,
            externals,
            sensors,
            modes,
            fastest_rate: rate,
            state: initial_state.clone(),
            initial_state,
            ext: vec![0.0; nd],
            sample: Sample {
                truth,
                ..Sample::default()
            },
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
        self.plant
            .truth(&self.state, u, &self.ext, &mut self.sample.truth);
        let t = &self.sample.truth;
        self.sample.measured = self
            .sensors
            .measure(t.motor_angle, t.motor_velocity, t.current);
        self.sample.index = self.index;
        self.sample.time = self.index as f64 * self.config.timing.sample_period;
        self.engine.advance(&mut self.state, u, &self.ext);
        self.index += 1;
        &self.sample
    }

    /// Runs `samples` consecutive steps and returns them as a [`Record`].
    pub fn run(&mut self, samples: usize) -> Record {
        let mut record =
            Record::with_capacity(self.plant.n, samples, self.config.timing.sample_period);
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
        self.engine.reset(&self.state);
        self.index = 0;
    }

    /// The modes of the chain driven by the free true motor (see [`modal_analysis`]).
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
}
