//! Actuator parameter-variation identification (paper eq. 15-21), offline, on a
//! record of the **unloaded** actuator.
//!
//! Unloaded, `τ_ref = 0` and the disturbance is the actuator's own:
//!
//! ```text
//! τ_par = ΔJ θ̈ + B_m θ̇ + τ_c tanh(θ̇/ω_s) - Δk_t i
//!         - Σ_h k_t (a_h i cos(h p θ) + b_h i sin(h p θ))  - Σ_h (c_h cos(hθ) + d_h sin(hθ)) + τ_0
//!       = φᵀ p,
//! ```
//!
//! linear in the parameters `p` (one per [`Regressor`] of the [`Basis`], each
//! documented with its sign). The fit solves `Q[φ]ᵀ p = τ̂_dis = Q[τ_par]`:
//! **every regressor passes through the same `Q`** as the disturbance estimate
//! (the paper regresses the filtered disturbance on unfiltered signals, which is
//! biased near `g`).
//!
//! # Identifiability and the scale anchor
//!
//! The unloaded actuator obeys `J_m θ̈ = k_t i (1 + ripple) + cogging - friction`,
//! so the regressors of all the terms present are linearly dependent: current,
//! velocity and acceleration alone determine the torque constant, inertia and
//! friction only up to one common scale (the paper's `H`, eq. 20, is rank
//! deficient). The [`Anchor`] fixes that scale: by default the mean torque
//! constant is taken as nominal (`Δk_t = 0`), or the rotor inertia is known.
//! Every torque estimated downstream (`τ̂_ref`, `k`, `B`, `τ̂_ext`) is in the
//! anchor's unit: if the true `k_t` is `s·k_anchor`, they all come out `1/s` of
//! the truth. [`Anchor::None`] with both the torque-constant and inertia columns
//! is refused with [`EstimatorError::RankDeficient`].

use crate::disturbance_observer::{DisturbanceObserver, NominalActuator, ObserverConfig};
use crate::error::{EstimatorError, positive};
use crate::filters::LowPass;
use crate::fit::{self, LeastSquaresReport};
use crate::sample::{AlignedSample, MeasuredSample, SampleAligner};

/// One term of the parameter-variation model `τ_par = Σ p_j φ_j` (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regressor {
    /// `φ = θ̈`; parameter `ΔJ = J_m - J_mo`, kg·m².
    InertiaMismatch,
    /// `φ = θ̇`; parameter viscous friction `B_m`, N·m·s/rad.
    ViscousFriction,
    /// `φ = tanh(θ̇/ω_s)`; parameter Coulomb level `τ_c`, N·m. The velocity
    /// scale `ω_s` (rad/s, > 0) is not fitted: it must be given.
    CoulombFriction {
        /// `ω_s`, rad/s.
        velocity_scale: f64,
    },
    /// `φ = -i`; parameter `Δk_t = k_t - k_to`, N·m/A.
    TorqueConstantError,
    /// `φ = -i cos(h p θ)` (electrical harmonic `h`, `p` pole pairs); parameter `k_t a_h`, N·m/A.
    RippleCos {
        /// Electrical harmonic order `h ≥ 1`.
        order: u32,
    },
    /// `φ = -i sin(h p θ)`; parameter `k_t b_h`, N·m/A.
    RippleSin {
        /// Electrical harmonic order `h ≥ 1`.
        order: u32,
    },
    /// `φ = -cos(h θ)` (mechanical harmonic); parameter cogging `c_h`, N·m.
    CoggingCos {
        /// Mechanical harmonic order `h ≥ 1`.
        order: u32,
    },
    /// `φ = -sin(h θ)`; parameter cogging `d_h`, N·m.
    CoggingSin {
        /// Mechanical harmonic order `h ≥ 1`.
        order: u32,
    },
    /// `φ = 1`; parameter a constant torque `τ_0`, N·m (e.g. a current-sensor offset).
    Offset,
}

impl Regressor {
    /// The forms [`Regressor::from_key`] accepts, for messages.
    pub const KEY_FORMS: &'static str = "inertia_mismatch, viscous_friction, coulomb_friction, torque_constant_error, ripple<h>_cos, ripple<h>_sin, cogging<h>_cos, cogging<h>_sin, offset";

    /// The name of a regressor's coefficient in reports and rig files
    /// (`inertia_mismatch`, `ripple6_cos`, ...).
    pub fn key(&self) -> String {
        match *self {
            Regressor::InertiaMismatch => "inertia_mismatch".into(),
            Regressor::ViscousFriction => "viscous_friction".into(),
            Regressor::CoulombFriction { .. } => "coulomb_friction".into(),
            Regressor::TorqueConstantError => "torque_constant_error".into(),
            Regressor::RippleCos { order } => format!("ripple{order}_cos"),
            Regressor::RippleSin { order } => format!("ripple{order}_sin"),
            Regressor::CoggingCos { order } => format!("cogging{order}_cos"),
            Regressor::CoggingSin { order } => format!("cogging{order}_sin"),
            Regressor::Offset => "offset".into(),
        }
    }

    /// A regressor from its key (the inverse of [`Regressor::key`]); `coulomb_scale` in rad/s
    /// is the velocity scale a `coulomb_friction` term takes (the key does not carry it).
    pub fn from_key(term: &str, coulomb_scale: f64) -> Option<Regressor> {
        let order = |rest: &str, suffix: &str| {
            rest.strip_suffix(suffix)
                .and_then(|h| h.parse::<u32>().ok())
                .filter(|h| *h >= 1)
        };
        Some(match term {
            "inertia_mismatch" => Regressor::InertiaMismatch,
            "viscous_friction" => Regressor::ViscousFriction,
            "coulomb_friction" => Regressor::CoulombFriction {
                velocity_scale: coulomb_scale,
            },
            "torque_constant_error" => Regressor::TorqueConstantError,
            "offset" => Regressor::Offset,
            t => {
                /// The cosine and sine regressors of harmonic `h`.
                type Pair = fn(u32) -> (Regressor, Regressor);
                let (rest, pair): (&str, Pair) = if let Some(rest) = t.strip_prefix("ripple") {
                    (rest, |order| {
                        (
                            Regressor::RippleCos { order },
                            Regressor::RippleSin { order },
                        )
                    })
                } else if let Some(rest) = t.strip_prefix("cogging") {
                    (rest, |order| {
                        (
                            Regressor::CoggingCos { order },
                            Regressor::CoggingSin { order },
                        )
                    })
                } else {
                    return None;
                };
                match (order(rest, "_cos"), order(rest, "_sin")) {
                    (Some(h), _) => pair(h).0,
                    (_, Some(h)) => pair(h).1,
                    _ => return None,
                }
            }
        })
    }

    /// Human-readable column name (used in reports and errors).
    pub fn name(&self) -> String {
        match self {
            Self::InertiaMismatch => "inertia mismatch ΔJ [θ̈]".into(),
            Self::ViscousFriction => "viscous friction B_m [θ̇]".into(),
            Self::CoulombFriction { velocity_scale } => {
                format!("Coulomb friction τ_c [tanh(θ̇/{velocity_scale})]")
            }
            Self::TorqueConstantError => "torque-constant error Δk_t [-i]".into(),
            Self::RippleCos { order } => format!("ripple k_t·a_{order} [-i cos({order}pθ)]"),
            Self::RippleSin { order } => format!("ripple k_t·b_{order} [-i sin({order}pθ)]"),
            Self::CoggingCos { order } => format!("cogging c_{order} [-cos({order}θ)]"),
            Self::CoggingSin { order } => format!("cogging d_{order} [-sin({order}θ)]"),
            Self::Offset => "offset τ_0 [1]".into(),
        }
    }

    /// `φ` at one aligned sample, for a motor with `pole_pairs` pole pairs.
    #[inline]
    pub fn value(&self, a: &AlignedSample, pole_pairs: u32) -> f64 {
        let p = pole_pairs as f64;
        match *self {
            Self::InertiaMismatch => a.acceleration,
            Self::ViscousFriction => a.velocity,
            Self::CoulombFriction { velocity_scale } => (a.velocity / velocity_scale).tanh(),
            Self::TorqueConstantError => -a.current,
            Self::RippleCos { order } => -a.current * (order as f64 * p * a.angle).cos(),
            Self::RippleSin { order } => -a.current * (order as f64 * p * a.angle).sin(),
            Self::CoggingCos { order } => -(order as f64 * a.angle).cos(),
            Self::CoggingSin { order } => -(order as f64 * a.angle).sin(),
            Self::Offset => 1.0,
        }
    }

    fn validate(&self) -> Result<(), EstimatorError> {
        match *self {
            Self::CoulombFriction { velocity_scale }
                if !(velocity_scale.is_finite() && velocity_scale > 0.0) =>
            {
                Err(EstimatorError::InvalidParameter {
                    name: "Coulomb velocity scale",
                    value: velocity_scale,
                    requirement: "finite and > 0",
                })
            }
            Self::RippleCos { order: 0 }
            | Self::RippleSin { order: 0 }
            | Self::CoggingCos { order: 0 }
            | Self::CoggingSin { order: 0 } => Err(EstimatorError::InvalidParameter {
                name: "harmonic order",
                value: 0.0,
                requirement: ">= 1",
            }),
            _ => Ok(()),
        }
    }
}

/// The regressor basis of the parameter-variation model.
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    /// The terms, in column order.
    pub regressors: Vec<Regressor>,
    /// Pole pairs `p` of the motor (electrical angle `p θ`), for ripple terms.
    pub pole_pairs: u32,
}

impl Basis {
    /// The paper's basis `[i, θ̇, θ̈]` (eq. 20): torque-constant error, viscous friction, inertia mismatch.
    pub fn paper() -> Self {
        Self {
            regressors: vec![
                Regressor::TorqueConstantError,
                Regressor::ViscousFriction,
                Regressor::InertiaMismatch,
            ],
            pole_pairs: 1,
        }
    }

    /// Add a term (builder style).
    pub fn with(mut self, r: Regressor) -> Self {
        self.regressors.push(r);
        self
    }

    /// Add the cosine and sine of electrical ripple harmonic `order`, for `pole_pairs` pole pairs.
    pub fn with_ripple(mut self, order: u32, pole_pairs: u32) -> Self {
        self.pole_pairs = pole_pairs;
        self.regressors.push(Regressor::RippleCos { order });
        self.regressors.push(Regressor::RippleSin { order });
        self
    }

    /// Add the cosine and sine of mechanical cogging harmonic `order`.
    pub fn with_cogging(mut self, order: u32) -> Self {
        self.regressors.push(Regressor::CoggingCos { order });
        self.regressors.push(Regressor::CoggingSin { order });
        self
    }

    /// Add smooth Coulomb friction with velocity scale `ω_s` (rad/s).
    pub fn with_coulomb(self, velocity_scale: f64) -> Self {
        self.with(Regressor::CoulombFriction { velocity_scale })
    }

    fn position(&self, r: Regressor) -> Option<usize> {
        self.regressors.iter().position(|x| *x == r)
    }
}

/// How the common scale of torque constant, inertia and friction is fixed (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Anchor {
    /// Mean torque constant = nominal `k_to` (`Δk_t = 0`). Default; the paper's Table I
    /// gives `k_to` independently through the speed constant `k_b`.
    #[default]
    NominalTorqueConstant,
    /// Mean torque constant known, N·m/A (e.g. from a back-EMF measurement).
    TorqueConstant(f64),
    /// Rotor inertia `J_m` known, kg·m².
    Inertia(f64),
    /// No anchor: fit every column (refused when the scale is unidentifiable).
    None,
}

/// Offline identification of the actuator's parameter variation (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorIdentification {
    /// Nominal actuator, `Q` bandwidth, sample period and timing: use the same as the streaming observers.
    pub observer: ObserverConfig,
    /// Regressor basis.
    pub basis: Basis,
    /// Scale anchor.
    pub anchor: Anchor,
    /// Samples at the start of the record left out of the fit (filters still run over them), s (≥ 0). Default 0.
    pub settle_time: f64,
    /// Rank tolerance on the equilibrated regressor matrix. Default [`fit::DEFAULT_RCOND`].
    pub rcond: f64,
}

impl ActuatorIdentification {
    /// Identification with the given observer settings and basis, nominal anchor, no settle window.
    pub fn new(observer: ObserverConfig, basis: Basis) -> Self {
        Self {
            observer,
            basis,
            anchor: Anchor::default(),
            settle_time: 0.0,
            rcond: fit::DEFAULT_RCOND,
        }
    }

    /// Set the anchor (builder style).
    pub fn anchor(mut self, anchor: Anchor) -> Self {
        self.anchor = anchor;
        self
    }

    /// Fit a record of the unloaded actuator (one [`MeasuredSample`] per control period).
    pub fn identify(&self, record: &[MeasuredSample]) -> Result<ActuatorReport, EstimatorError> {
        self.observer.validate()?;
        let dt = self.observer.sample_period;
        let nominal = self.observer.nominal;
        for r in &self.basis.regressors {
            r.validate()?;
        }
        // Resolve the anchor into a fixed parameter (added to the basis if absent).
        let mut basis = self.basis.clone();
        let fixed_term = match self.anchor {
            Anchor::NominalTorqueConstant => Some((Regressor::TorqueConstantError, 0.0)),
            Anchor::TorqueConstant(k) => {
                positive("anchored torque constant", k)?;
                Some((Regressor::TorqueConstantError, k - nominal.torque_constant))
            }
            Anchor::Inertia(j) => {
                positive("anchored rotor inertia", j)?;
                Some((Regressor::InertiaMismatch, j - nominal.inertia))
            }
            Anchor::None => None,
        };
        let mut fixed = vec![false; basis.regressors.len()];
        let mut coefficients = vec![0.0; basis.regressors.len()];
        if let Some((r, value)) = fixed_term {
            let idx = match basis.position(r) {
                Some(i) => i,
                None => {
                    basis.regressors.push(r);
                    fixed.push(false);
                    coefficients.push(0.0);
                    basis.regressors.len() - 1
                }
            };
            fixed[idx] = true;
            coefficients[idx] = value;
        }
        for (i, r) in basis.regressors.iter().enumerate() {
            if basis.regressors[..i].contains(r) {
                return Err(EstimatorError::RankDeficient {
                    rank: basis.regressors.len() - 1,
                    columns: basis.regressors.len(),
                    dependent: vec![r.name()],
                    note: "the basis lists this regressor twice",
                });
            }
        }

        // Align, drop the warm-up sample (t_{-1}), filter every column with the same Q.
        let aligned = SampleAligner::align(self.observer.timing, dt, record);
        let aligned = aligned.get(1..).unwrap_or(&[]);
        let skip = (self.settle_time.max(0.0) / dt).round() as usize;
        let p = basis.regressors.len();
        if aligned.len() <= skip + p + 1 {
            return Err(EstimatorError::RecordTooShort {
                needed: skip + p + 3,
                got: record.len(),
            });
        }
        let dob = DisturbanceObserver::new(self.observer)?;
        let q = LowPass::new(self.observer.bandwidth, dt)?;
        let filt = |f: &dyn Fn(&AlignedSample) -> f64| -> Vec<f64> {
            let mut q = q.clone();
            let mut out: Vec<f64> = aligned.iter().map(|a| q.step(f(a))).collect();
            out.drain(..skip);
            out
        };
        let mut rhs = filt(&|a| dob.raw_disturbance(a));
        let mut names = Vec::new();
        let mut columns = Vec::new();
        let mut free_index = Vec::new();
        for (j, r) in basis.regressors.iter().enumerate() {
            let col = filt(&|a| r.value(a, basis.pole_pairs));
            if fixed[j] {
                for (y, c) in rhs.iter_mut().zip(&col) {
                    *y -= coefficients[j] * c;
                }
            } else {
                names.push(r.name());
                columns.push(col);
                free_index.push(j);
            }
        }
        let fit = fit::least_squares(&names, &columns, &rhs, self.rcond)?;
        let has = |r: Regressor| free_index.iter().any(|&j| basis.regressors[j] == r);
        if has(Regressor::TorqueConstantError) && has(Regressor::InertiaMismatch) {
            // Numerically full rank only through discretization error or noise:
            // the scale is structurally unidentifiable (module docs).
            return Err(EstimatorError::RankDeficient {
                rank: names.len() - 1,
                columns: names.len(),
                dependent: names,
                note: "unloaded actuator: J_m θ̈ = k_t i - friction ± ripple ties torque constant, inertia and \
                       every other term to one common scale; anchor it (Anchor::NominalTorqueConstant, \
                       Anchor::TorqueConstant or Anchor::Inertia)",
            });
        }
        let mut standard_errors = vec![0.0; p];
        for (f, &j) in free_index.iter().enumerate() {
            coefficients[j] = fit.values[f];
            standard_errors[j] = fit.standard_errors[f];
        }
        Ok(ActuatorReport {
            nominal,
            observer: self.observer,
            basis,
            anchor: self.anchor,
            coefficients,
            standard_errors,
            fixed,
            fit,
        })
    }
}

/// The identified parameter-variation model and how far to trust it.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorReport {
    /// Nominal actuator the model is relative to.
    pub nominal: NominalActuator,
    /// Observer settings used for the fit (the reflected-torque observer must use the same).
    pub observer: ObserverConfig,
    /// The basis, including the anchored term if the anchor added it.
    pub basis: Basis,
    /// The anchor used.
    pub anchor: Anchor,
    /// One coefficient per regressor of `basis` (units: see [`Regressor`]).
    pub coefficients: Vec<f64>,
    /// Standard error per coefficient (0 for the anchored one).
    pub standard_errors: Vec<f64>,
    /// True for the coefficient fixed by the anchor.
    pub fixed: Vec<bool>,
    /// The least-squares report over the free columns (condition number, rank, residuals).
    pub fit: LeastSquaresReport,
}

impl ActuatorReport {
    /// The report of a perfectly nominal actuator (no variation, nominal anchor):
    /// the reflected-torque observer then returns the plain DOB estimate.
    pub fn nominal(observer: ObserverConfig) -> Self {
        Self {
            nominal: observer.nominal,
            observer,
            basis: Basis {
                regressors: vec![Regressor::TorqueConstantError],
                pole_pairs: 1,
            },
            anchor: Anchor::NominalTorqueConstant,
            coefficients: vec![0.0],
            standard_errors: vec![0.0],
            fixed: vec![true],
            fit: LeastSquaresReport {
                names: Vec::new(),
                values: Vec::new(),
                standard_errors: Vec::new(),
                condition_number: 1.0,
                singular_values: Vec::new(),
                rank: 0,
                residual_rms: 0.0,
                rhs_rms: 0.0,
                samples: 0,
            },
        }
    }

    /// Coefficient and standard error of a regressor, if in the basis.
    pub fn coefficient(&self, r: Regressor) -> Option<(f64, f64)> {
        let i = self.basis.position(r)?;
        Some((self.coefficients[i], self.standard_errors[i]))
    }

    /// Mean torque constant `k_to + Δk_t`, N·m/A.
    pub fn torque_constant(&self) -> f64 {
        self.nominal.torque_constant
            + self
                .coefficient(Regressor::TorqueConstantError)
                .map_or(0.0, |c| c.0)
    }

    /// Rotor inertia `J_mo + ΔJ`, kg·m² (in the anchor's scale).
    pub fn rotor_inertia(&self) -> f64 {
        self.nominal.inertia
            + self
                .coefficient(Regressor::InertiaMismatch)
                .map_or(0.0, |c| c.0)
    }

    /// Relative ripple coefficients `(a_h, b_h)` of electrical harmonic `order`, if in the basis.
    pub fn ripple(&self, order: u32) -> Option<(f64, f64)> {
        let kt = self.torque_constant();
        let a = self.coefficient(Regressor::RippleCos { order })?.0 / kt;
        let b = self.coefficient(Regressor::RippleSin { order })?.0 / kt;
        Some((a, b))
    }

    /// `τ_par = φᵀ p` at one aligned sample (unfiltered), N·m.
    pub fn parameter_variation(&self, a: &AlignedSample) -> f64 {
        self.basis
            .regressors
            .iter()
            .zip(&self.coefficients)
            .map(|(r, c)| c * r.value(a, self.basis.pole_pairs))
            .sum()
    }
}

impl std::fmt::Display for ActuatorReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "actuator identification (anchor {:?})", self.anchor)?;
        for (j, r) in self.basis.regressors.iter().enumerate() {
            let tag = if self.fixed[j] { " (anchored)" } else { "" };
            writeln!(
                f,
                "  {:<44} {:>14.6e} ± {:.2e}{tag}",
                r.name(),
                self.coefficients[j],
                self.standard_errors[j]
            )?;
        }
        writeln!(
            f,
            "  torque constant {:.6e} N·m/A, rotor inertia {:.6e} kg·m²",
            self.torque_constant(),
            self.rotor_inertia()
        )?;
        write!(f, "{}", self.fit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_regressor_key_reads_back_as_the_same_regressor() {
        let all = [
            Regressor::InertiaMismatch,
            Regressor::ViscousFriction,
            Regressor::CoulombFriction {
                velocity_scale: 0.05,
            },
            Regressor::TorqueConstantError,
            Regressor::RippleCos { order: 6 },
            Regressor::RippleSin { order: 12 },
            Regressor::CoggingCos { order: 1 },
            Regressor::CoggingSin { order: 36 },
            Regressor::Offset,
        ];
        for r in all {
            assert_eq!(Regressor::from_key(&r.key(), 0.05), Some(r), "{}", r.key());
        }
        for bad in [
            "ripple0_cos",
            "ripple_cos",
            "ripple6",
            "cogging-1_sin",
            "Offset",
            "",
        ] {
            assert_eq!(Regressor::from_key(bad, 0.05), None, "{bad:?}");
        }
    }

    /// True actuator for synthesis.
    struct Truth {
        j: f64,
        kt: f64,
        bm: f64,
        coulomb: f64,
        ws: f64,
        ripple: Vec<(u32, f64, f64)>,
        cogging: Vec<(u32, f64, f64)>,
        p: u32,
    }

    /// A record on which the aligned discrete motor equation holds exactly:
    /// choose the motion, solve for the (zero-order-held) current.
    fn synthesize(t: &Truth, dt: f64, n: usize) -> Vec<MeasuredSample> {
        let theta = |k: i64| {
            let s = k as f64 * dt;
            3.0 * s + 0.4 * (9.0 * s).sin() + 0.05 * (41.0 * s).cos() + 0.3 * (2.3 * s).sin()
        };
        let v = |k: i64| (theta(k) - theta(k - 1)) / dt;
        let mut u_prev = f64::NAN;
        let mut out = Vec::with_capacity(n);
        for k in 0..n as i64 {
            let a = (v(k + 1) - v(k)) / dt;
            let w = 0.5 * (v(k) + v(k + 1));
            let th = theta(k);
            let pe = t.p as f64 * th;
            let rip: f64 = t
                .ripple
                .iter()
                .map(|&(h, a, b)| a * (h as f64 * pe).cos() + b * (h as f64 * pe).sin())
                .sum();
            let cog: f64 = t
                .cogging
                .iter()
                .map(|&(h, c, d)| c * (h as f64 * th).cos() + d * (h as f64 * th).sin())
                .sum();
            let fric = t.bm * w + t.coulomb * (w / t.ws).tanh();
            let i_bar = (t.j * a + fric - cog) / (t.kt * (1.0 + rip));
            let u = if k == 0 { i_bar } else { 2.0 * i_bar - u_prev };
            u_prev = u;
            out.push(MeasuredSample {
                current: u,
                angle: th,
                velocity: v(k),
            });
        }
        out
    }

    fn truth() -> Truth {
        Truth {
            j: 2.3e-5,
            kt: 0.0406,
            bm: 2e-5,
            coulomb: 3e-4,
            ws: 0.5,
            ripple: vec![(6, 0.02, -0.01)],
            cogging: vec![(4, 1e-4, 5e-5)],
            p: 4,
        }
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn every_basis_recovers_exact_parameters_on_noise_free_data() {
        let dt = 1e-4;
        let obs = ObserverConfig::paper(dt);
        // Each basis is matched by a truth that contains exactly its terms.
        let full = Basis::paper()
            .with_coulomb(0.5)
            .with_ripple(6, 4)
            .with_cogging(4);
        let cases: Vec<(&str, Basis, Truth)> = vec![
            (
                "paper",
                Basis::paper(),
                Truth {
                    coulomb: 0.0,
                    ripple: vec![],
                    cogging: vec![],
                    ..truth()
                },
            ),
            (
                "coulomb",
                Basis::paper().with_coulomb(0.5),
                Truth {
                    ripple: vec![],
                    cogging: vec![],
                    ..truth()
                },
            ),
            (
                "ripple",
                Basis::paper().with_ripple(6, 4),
                Truth {
                    coulomb: 0.0,
                    cogging: vec![],
                    ..truth()
                },
            ),
            (
                "cogging",
                Basis::paper().with_cogging(4),
                Truth {
                    coulomb: 0.0,
                    ripple: vec![],
                    ..truth()
                },
            ),
            ("full", full.clone(), truth()),
            ("full+offset", full.with(Regressor::Offset), truth()),
        ];
        for (name, basis, tr) in cases {
            let rec = synthesize(&tr, dt, 40_000);
            for anchor in [Anchor::TorqueConstant(tr.kt), Anchor::Inertia(tr.j)] {
                let rep = ActuatorIdentification::new(obs, basis.clone())
                    .anchor(anchor)
                    .identify(&rec)
                    .unwrap();
                assert!(
                    rel(rep.rotor_inertia(), tr.j) < 1e-6,
                    "{name} {anchor:?} J {}",
                    rep.rotor_inertia()
                );
                assert!(
                    rel(rep.torque_constant(), tr.kt) < 1e-6,
                    "{name} {anchor:?} kt"
                );
                let bm = rep.coefficient(Regressor::ViscousFriction).unwrap().0;
                assert!(rel(bm, tr.bm) < 1e-6, "{name} {anchor:?} B_m {bm}");
                if tr.coulomb > 0.0 {
                    let c = rep
                        .coefficient(Regressor::CoulombFriction {
                            velocity_scale: 0.5,
                        })
                        .unwrap()
                        .0;
                    assert!(rel(c, tr.coulomb) < 1e-6, "{name} coulomb {c}");
                }
                for &(h, a, b) in &tr.ripple {
                    let (ea, eb) = rep.ripple(h).unwrap();
                    assert!(
                        rel(ea, a) < 1e-6 && rel(eb, b) < 1e-6,
                        "{name} ripple {ea} {eb}"
                    );
                }
                for &(h, c, d) in &tr.cogging {
                    let ec = rep
                        .coefficient(Regressor::CoggingCos { order: h })
                        .unwrap()
                        .0;
                    let ed = rep
                        .coefficient(Regressor::CoggingSin { order: h })
                        .unwrap()
                        .0;
                    assert!(
                        rel(ec, c) < 1e-6 && rel(ed, d) < 1e-6,
                        "{name} cogging {ec} {ed}"
                    );
                }
                if let Some((off, _)) = rep.coefficient(Regressor::Offset) {
                    assert!(off.abs() < 1e-12, "{name} offset {off}");
                }
                assert_eq!(rep.fit.rank, rep.fit.names.len());
                assert!(rep.fit.condition_number.is_finite());
            }
        }
    }

    #[test]
    fn nominal_anchor_scales_everything_by_the_torque_constant_ratio() {
        let dt = 1e-4;
        let tr = Truth {
            kt: 0.0406 * 1.05,
            coulomb: 0.0,
            cogging: vec![],
            ..truth()
        };
        let rec = synthesize(&tr, dt, 30_000);
        let rep = ActuatorIdentification::new(
            ObserverConfig::paper(dt),
            Basis::paper().with_ripple(6, 4),
        )
        .identify(&rec)
        .unwrap();
        assert!(rel(rep.rotor_inertia(), tr.j / 1.05) < 1e-6);
        let bm = rep.coefficient(Regressor::ViscousFriction).unwrap().0;
        assert!(rel(bm, tr.bm / 1.05) < 1e-6);
        // Relative ripple is scale-free.
        assert!(rel(rep.ripple(6).unwrap().0, 0.02) < 1e-6);
    }

    #[test]
    fn paper_basis_without_anchor_is_refused_naming_the_dependent_columns() {
        let dt = 1e-4;
        let tr = Truth {
            coulomb: 0.0,
            ripple: vec![],
            cogging: vec![],
            ..truth()
        };
        let rec = synthesize(&tr, dt, 20_000);
        let err = ActuatorIdentification::new(ObserverConfig::paper(dt), Basis::paper())
            .anchor(Anchor::None)
            .identify(&rec)
            .unwrap_err();
        match err {
            EstimatorError::RankDeficient {
                dependent, columns, ..
            } => {
                assert_eq!(columns, 3);
                for r in Basis::paper().regressors {
                    assert!(
                        dependent.contains(&r.name()),
                        "{dependent:?} lacks {}",
                        r.name()
                    );
                }
            }
            e => panic!("expected RankDeficient, got {e}"),
        }
    }
}
