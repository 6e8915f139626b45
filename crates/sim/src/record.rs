//! A run of consecutive samples, stored as struct-of-arrays.
//!
//! Field names mirror [`Sample`]: `record.measured.current[k]` is
//! `sample.measured.current` of the `k`-th recorded sample, and per-mass
//! quantities are indexed `[mass][sample]` with mass `0..n` standing for
//! masses `1..=n`: `record.truth.angles[2][k]` is `θ_3(t_k)`.

use crate::sample::Sample;

/// Measured signals, one entry per sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeasuredRecord {
    /// Current reading, A.
    pub current: Vec<f64>,
    /// Encoder angle, rad.
    pub angle: Vec<f64>,
    /// Velocity reading, rad/s.
    pub velocity: Vec<f64>,
    /// Extra sensor readings ([`Sample::extra`]), `[sensor][sample]`: one vector per extra
    /// sensor, in the order of [`crate::SimConfig::extra_sensors`]. Empty without extra sensors.
    pub extra: Vec<Vec<f64>>,
}

/// Actuator disturbance parts, one entry per sample (N·m); see [`crate::sample::ActuatorTruth`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ActuatorRecord {
    /// `(J_m - J_mo) θ̈_m`.
    pub inertia_mismatch: Vec<f64>,
    /// `(k_t - k_to) i`.
    pub torque_constant_error: Vec<f64>,
    /// Ripple torque.
    pub ripple: Vec<f64>,
    /// Cogging torque.
    pub cogging: Vec<f64>,
    /// Friction torque.
    pub friction: Vec<f64>,
    /// `τ_par`.
    pub parameter_variation: Vec<f64>,
    /// `τ_dis = τ_ref + τ_par`.
    pub total_disturbance: Vec<f64>,
}

/// Ground truth, one entry per sample; per-mass fields are `[mass][sample]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TruthRecord {
    /// `θ_m`, rad.
    pub motor_angle: Vec<f64>,
    /// `θ̇_m`, rad/s.
    pub motor_velocity: Vec<f64>,
    /// `θ̈_m`, rad/s².
    pub motor_acceleration: Vec<f64>,
    /// Current command `u_k`, A.
    pub current_command: Vec<f64>,
    /// True motor current, A.
    pub current: Vec<f64>,
    /// `θ_i`, rad, `[mass][sample]`.
    pub angles: Vec<Vec<f64>>,
    /// `θ̇_i`, rad/s, `[mass][sample]`.
    pub velocities: Vec<Vec<f64>>,
    /// `θ̈_i`, rad/s², `[mass][sample]`.
    pub accelerations: Vec<Vec<f64>>,
    /// Link torques `τ_i`, N·m, `[link][sample]`.
    pub link_torques: Vec<Vec<f64>>,
    /// `τ_ref`, N·m.
    pub reflected_torque: Vec<f64>,
    /// External torque on each mass, N·m, `[mass][sample]`.
    pub external_torques: Vec<Vec<f64>>,
    /// Ground torque on each mass, N·m, `[mass][sample]` (zeros without ground terms).
    pub ground_torques: Vec<Vec<f64>>,
    /// Motor torque `τ_m`, N·m.
    pub motor_torque: Vec<f64>,
    /// Actuator disturbance parts.
    pub actuator: ActuatorRecord,
}

/// Consecutive samples of one run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Record {
    /// Sample period `dt`, s.
    pub sample_period: f64,
    /// Sample index `k` of each sample.
    pub index: Vec<u64>,
    /// Sample time `t_k = k·dt`, s.
    pub time: Vec<f64>,
    /// What the drive measured.
    pub measured: MeasuredRecord,
    /// Ground truth.
    pub truth: TruthRecord,
}

fn per_mass(n: usize, cap: usize) -> Vec<Vec<f64>> {
    (0..n).map(|_| Vec::with_capacity(cap)).collect()
}

impl Record {
    /// An empty record for a chain of `masses` masses, with room for `capacity` samples.
    pub fn with_capacity(masses: usize, capacity: usize, sample_period: f64) -> Self {
        let v = || Vec::with_capacity(capacity);
        Self {
            sample_period,
            index: Vec::with_capacity(capacity),
            time: v(),
            measured: MeasuredRecord {
                current: v(),
                angle: v(),
                velocity: v(),
                extra: Vec::new(),
            },
            truth: TruthRecord {
                motor_angle: v(),
                motor_velocity: v(),
                motor_acceleration: v(),
                current_command: v(),
                current: v(),
                angles: per_mass(masses, capacity),
                velocities: per_mass(masses, capacity),
                accelerations: per_mass(masses, capacity),
                link_torques: per_mass(masses, capacity),
                reflected_torque: v(),
                external_torques: per_mass(masses, capacity),
                ground_torques: per_mass(masses, capacity),
                motor_torque: v(),
                actuator: ActuatorRecord {
                    inertia_mismatch: v(),
                    torque_constant_error: v(),
                    ripple: v(),
                    cogging: v(),
                    friction: v(),
                    parameter_variation: v(),
                    total_disturbance: v(),
                },
            },
        }
    }

    /// Empties the record and keeps its capacity (and its masses and extra sensors): a
    /// caller that records a long run a chunk at a time reuses one record.
    pub fn clear(&mut self) {
        let Self {
            sample_period: _,
            index,
            time,
            measured,
            truth,
        } = self;
        index.clear();
        time.clear();
        let MeasuredRecord {
            current,
            angle,
            velocity,
            extra,
        } = measured;
        for v in [current, angle, velocity]
            .into_iter()
            .chain(extra.iter_mut())
        {
            v.clear();
        }
        let TruthRecord {
            motor_angle,
            motor_velocity,
            motor_acceleration,
            current_command,
            current,
            angles,
            velocities,
            accelerations,
            link_torques,
            reflected_torque,
            external_torques,
            ground_torques,
            motor_torque,
            actuator,
        } = truth;
        let ActuatorRecord {
            inertia_mismatch,
            torque_constant_error,
            ripple,
            cogging,
            friction,
            parameter_variation,
            total_disturbance,
        } = actuator;
        let single = [
            motor_angle,
            motor_velocity,
            motor_acceleration,
            current_command,
            current,
            reflected_torque,
            motor_torque,
            inertia_mismatch,
            torque_constant_error,
            ripple,
            cogging,
            friction,
            parameter_variation,
            total_disturbance,
        ];
        let per_mass = [
            angles,
            velocities,
            accelerations,
            link_torques,
            external_torques,
            ground_torques,
        ];
        for v in single
            .into_iter()
            .chain(per_mass.into_iter().flat_map(|m| m.iter_mut()))
        {
            v.clear();
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// True when no sample is recorded.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Number of masses `n`.
    pub fn masses(&self) -> usize {
        self.truth.angles.len()
    }

    /// Appends one sample. Panics if the sample's mass count differs from the record's, or
    /// its extra-sensor count does (an empty record takes the first sample's extra sensors).
    pub fn push(&mut self, s: &Sample) {
        assert_eq!(
            s.truth.angles.len(),
            self.masses(),
            "sample and record mass counts differ"
        );
        if self.measured.extra.len() != s.extra.len() && self.is_empty() {
            let cap = self.time.capacity();
            self.measured.extra = per_mass(s.extra.len(), cap);
        }
        assert_eq!(
            s.extra.len(),
            self.measured.extra.len(),
            "sample and record extra-sensor counts differ"
        );
        for (r, &x) in self.measured.extra.iter_mut().zip(&s.extra) {
            r.push(x);
        }
        self.index.push(s.index);
        self.time.push(s.time);
        self.measured.current.push(s.measured.current);
        self.measured.angle.push(s.measured.angle);
        self.measured.velocity.push(s.measured.velocity);
        let t = &mut self.truth;
        let st = &s.truth;
        t.motor_angle.push(st.motor_angle);
        t.motor_velocity.push(st.motor_velocity);
        t.motor_acceleration.push(st.motor_acceleration);
        t.current_command.push(st.current_command);
        t.current.push(st.current);
        for i in 0..st.angles.len() {
            t.angles[i].push(st.angles[i]);
            t.velocities[i].push(st.velocities[i]);
            t.accelerations[i].push(st.accelerations[i]);
            t.link_torques[i].push(st.link_torques[i]);
            t.external_torques[i].push(st.external_torques[i]);
            t.ground_torques[i].push(st.ground_torques[i]);
        }
        t.reflected_torque.push(st.reflected_torque);
        t.motor_torque.push(st.motor_torque);
        let a = &mut t.actuator;
        let sa = &st.actuator;
        a.inertia_mismatch.push(sa.inertia_mismatch);
        a.torque_constant_error.push(sa.torque_constant_error);
        a.ripple.push(sa.ripple);
        a.cogging.push(sa.cogging);
        a.friction.push(sa.friction);
        a.parameter_variation.push(sa.parameter_variation);
        a.total_disturbance.push(sa.total_disturbance);
    }
}
