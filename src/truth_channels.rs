//! The truth a run is judged against, as channels: the motor, each mass (absolute and
//! relative to the motor), each link's twist and torque, the centroid, the reflected and
//! the external torque. With gears every mass quantity is referred to the motor side as
//! the estimators' are (`θ'_i = G_i θ_i`, torques `/G_i`; the simulator reports each
//! body's own).
//!
//! One definition, [`TruthRow`], computes them sample by sample: the bounded main run
//! (`simulated::execute_bounded`) fills a row from each [`sim::Sample`] as it comes, and
//! [`truth_channels_in`] builds a record's channels from the same rows, so the two cannot
//! drift apart.

use flexsense_sim as sim;

use crate::channels::{Channel, Source};

/// The truth's values at one sample, read by mass.
trait TruthAt {
    /// `(motor angle rad, motor velocity rad/s, current A, reflected torque N·m)`.
    fn motor(&self) -> (f64, f64, f64, f64);
    /// Mass `i`'s (0-based) `(angle rad, velocity rad/s, link torque N·m, external
    /// torque N·m)`, in its own body's units.
    fn mass(&self, i: usize) -> (f64, f64, f64, f64);
}

impl TruthAt for sim::Truth {
    #[inline]
    fn motor(&self) -> (f64, f64, f64, f64) {
        (
            self.motor_angle,
            self.motor_velocity,
            self.current,
            self.reflected_torque,
        )
    }

    #[inline]
    fn mass(&self, i: usize) -> (f64, f64, f64, f64) {
        (
            self.angles[i],
            self.velocities[i],
            self.link_torques[i],
            self.external_torques[i],
        )
    }
}

/// Sample `k` of a record's truth.
struct RecordAt<'a>(&'a sim::record::TruthRecord, usize);

impl TruthAt for RecordAt<'_> {
    #[inline]
    fn motor(&self) -> (f64, f64, f64, f64) {
        let (t, k) = (self.0, self.1);
        (
            t.motor_angle[k],
            t.motor_velocity[k],
            t.current[k],
            t.reflected_torque[k],
        )
    }

    #[inline]
    fn mass(&self, i: usize) -> (f64, f64, f64, f64) {
        let (t, k) = (self.0, self.1);
        (
            t.angles[i][k],
            t.velocities[i][k],
            t.link_torques[i][k],
            t.external_torques[i][k],
        )
    }
}

/// The truth's channels of one sample, in a fixed order ([`TruthRow::names`]): O(n) per
/// sample, no allocation.
#[derive(Debug, Clone)]
pub struct TruthRow {
    /// Each mass's cumulative gear ratio `G_i` (1 without gears).
    ratios: Vec<f64>,
    /// The masses' referred inertias, kg·m², and their sum.
    inertias: Vec<f64>,
    total_inertia: f64,
}

impl TruthRow {
    /// The row of `chain`'s truth.
    pub fn new(chain: &sim::Chain) -> Self {
        let inertias = chain.referred().inertias;
        Self {
            ratios: chain.cumulative_ratios(),
            total_inertia: inertias.iter().sum(),
            inertias,
        }
    }

    /// `(quantity, unit)` of each value of the row, in order.
    pub fn names(&self) -> Vec<(String, &'static str)> {
        let n = self.ratios.len();
        let mut names: Vec<(String, &'static str)> = vec![
            ("motor.angle".into(), "rad"),
            ("motor.velocity".into(), "rad/s"),
            ("motor.current".into(), "A"),
        ];
        for i in 1..=n {
            names.push((format!("mass{i}.angle"), "rad"));
            names.push((format!("mass{i}.velocity"), "rad/s"));
            names.push((format!("mass{i}.deflection"), "rad"));
            names.push((format!("mass{i}.deflection_rate"), "rad/s"));
            names.push((format!("link{i}.twist"), "rad"));
            // The spring's torque referred to the motor (the simulator's is the physical one).
            names.push((format!("link{i}.torque"), "N·m"));
        }
        // The torque the motor feels (the simulator's is already link 1's over its ratio).
        names.push(("reflected_torque".into(), "N·m"));
        if n > 0 {
            names.push(("centroid.deflection".into(), "rad"));
            names.push(("centroid.angle".into(), "rad"));
            // The external torques' sum referred to the motor side, `Σ τ_i / G_i` (their
            // plain sum without gears): what the estimators' single external torque is.
            names.push(("external_torque".into(), "N·m"));
        }
        names
    }

    /// The values of one sample's truth into `out` (as long as [`TruthRow::names`]).
    #[inline]
    pub fn fill(&self, truth: &sim::Truth, out: &mut [f64]) {
        self.fill_from(truth, out);
    }

    #[inline]
    fn fill_from(&self, t: &impl TruthAt, out: &mut [f64]) {
        let g = &self.ratios;
        let n = g.len();
        let (motor_angle, motor_velocity, current, reflected) = t.motor();
        out[0] = motor_angle;
        out[1] = motor_velocity;
        out[2] = current;
        let mut previous = motor_angle;
        let (mut centroid, mut external) = (0.0, 0.0);
        for (i, row) in out[3..3 + 6 * n].chunks_exact_mut(6).enumerate() {
            let (angle, velocity, link_torque, external_torque) = t.mass(i);
            let (angle, velocity) = (g[i] * angle, g[i] * velocity);
            row[0] = angle;
            row[1] = velocity;
            row[2] = motor_angle - angle;
            row[3] = motor_velocity - velocity;
            row[4] = previous - angle;
            row[5] = link_torque / g[i];
            previous = angle;
            centroid += self.inertias[i] * angle;
            external += external_torque / g[i];
        }
        out[3 + 6 * n] = reflected;
        if n > 0 {
            let centroid = centroid / self.total_inertia;
            out[4 + 6 * n] = motor_angle - centroid;
            out[5 + 6 * n] = centroid;
            out[6 + 6 * n] = external;
        }
    }
}

/// The truth's channels of `range` of a record of `chain`, appended to `out` (module
/// docs; [`TruthRow`]'s values and order).
pub fn truth_channels_in(
    r: &sim::Record,
    chain: &sim::Chain,
    range: std::ops::Range<usize>,
    out: &mut Vec<Channel>,
) {
    let row = TruthRow::new(chain);
    let names = row.names();
    let mut columns: Vec<Vec<f64>> = names
        .iter()
        .map(|_| Vec::with_capacity(range.len()))
        .collect();
    let mut values = vec![0.0; names.len()];
    for k in range {
        row.fill_from(&RecordAt(&r.truth, k), &mut values);
        for (c, v) in columns.iter_mut().zip(&values) {
            c.push(*v);
        }
    }
    out.extend(
        names
            .into_iter()
            .zip(columns)
            .map(|((quantity, unit), values)| Channel {
                quantity,
                source: Source::Truth,
                unit,
                values,
            }),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A geared chain with external torques: a sample's row equals the record's channels
    /// at that sample, and each value is the quantity it names (referred by the gears).
    #[test]
    fn rows_are_the_referred_truth_and_match_the_record() {
        let mut chain = sim::Chain::uniform(vec![1e-3, 2e-3], 10.0, 1e-3);
        chain.gear_ratios = vec![2.0, 3.0];
        let mut cfg = sim::SimConfig::new(
            chain.clone(),
            sim::Signal::Sine(sim::signal::Sine::new(0.5, 40.0)),
        );
        cfg.external = vec![sim::ExternalTorque::Signal {
            mass: 2,
            signal: sim::Signal::Constant(0.01),
        }];
        let mut s = sim::Simulator::new(cfg).unwrap();
        let mut record = sim::Record::with_capacity(2, 50, 1e-4);
        let row = TruthRow::new(&chain);
        let names = row.names();
        let mut values = vec![0.0; names.len()];
        let mut rows = Vec::new();
        for _ in 0..50 {
            let sample = s.step();
            row.fill(&sample.truth, &mut values);
            rows.push(values.clone());
            record.push(sample);
        }
        let mut channels = Vec::new();
        truth_channels_in(&record, &chain, 0..50, &mut channels);
        assert_eq!(channels.len(), names.len());
        for (j, c) in channels.iter().enumerate() {
            assert_eq!(c.quantity, names[j].0);
            for (k, r) in rows.iter().enumerate() {
                assert_eq!(
                    c.values[k].to_bits(),
                    r[j].to_bits(),
                    "{} at {k}",
                    c.quantity
                );
            }
        }
        // Sample 49 by hand: G = (2, 6), θ'_i = G_i θ_i.
        let t = &record.truth;
        let at = |q: &str| rows[49][names.iter().position(|n| n.0 == q).unwrap()];
        let (m, a1, a2) = (
            t.motor_angle[49],
            2.0 * t.angles[0][49],
            6.0 * t.angles[1][49],
        );
        assert_eq!(at("mass2.angle"), a2);
        assert_eq!(at("mass1.deflection"), m - a1);
        assert_eq!(at("link2.twist"), a1 - a2);
        assert_eq!(at("link2.torque"), t.link_torques[1][49] / 6.0);
        // Referred inertias J_i / G_i².
        let (j1, j2) = (1e-3 / 4.0, 2e-3 / 36.0);
        let centroid = (j1 * a1 + j2 * a2) / (j1 + j2);
        assert!((at("centroid.angle") - centroid).abs() < 1e-15 * (1.0 + a2.abs()));
        assert_eq!(at("centroid.deflection"), m - at("centroid.angle"));
        assert_eq!(at("external_torque"), 0.01 / 6.0);
        assert_ne!(at("external_torque"), 0.0);
    }
}
