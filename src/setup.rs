//! What the estimators are told: the engineer's model of the drive and the chain,
//! the estimator settings and how each identification phase is done.
//!
//! Format-free: a scenario's `[model]` and phase sections
//! ([`crate::scenario::convert`]) and a rig file ([`crate::rig`]) both become a
//! [`Setup`], through the one validation of [`crate::model_section`]. Nothing here is
//! the simulator's truth unless a scenario asked for it field by field (`= "truth"`);
//! each such field is an [`Oracle`], and every output that depends on one is marked
//! ([`Model::oracles_for`]).

use flexsense_estimators::actuator_identification::{Basis, Regressor};
use flexsense_estimators::disturbance_observer::NominalActuator;
use flexsense_estimators::filters::Differentiator;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::fullband_identification::Parameterization;
use flexsense_estimators::kalman::{EncoderNoise, FusedSensor, GainMode, KalmanTuning};
use flexsense_estimators::sample::SampleTiming;
use flexsense_estimators::stiffness_identification::Mode;

/// `Q` bandwidth of the offline identification phases, rad/s (paper Table I).
pub const IDENTIFICATION_BANDWIDTH: f64 = 100.0;

/// A term of the actuator regressor basis, as named in scenario and rig files.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BasisTerm {
    /// `current` (torque-constant error, `-i`).
    Current,
    /// `velocity` (viscous friction).
    Velocity,
    /// `acceleration` (inertia mismatch).
    Acceleration,
    /// `coulomb` (smooth Coulomb friction `tanh(ω/ω_s)` with the model's velocity scale, rad/s).
    Coulomb(f64),
    /// `ripple:<h>` (cos and sin of electrical harmonic h).
    Ripple(u32),
    /// `cogging:<h>` (cos and sin of mechanical harmonic h).
    Cogging(u32),
    /// `offset` (a constant torque).
    Offset,
}

impl BasisTerm {
    /// The name in files (`ripple:6`, ...).
    pub fn name(self) -> String {
        match self {
            BasisTerm::Current => "current".into(),
            BasisTerm::Velocity => "velocity".into(),
            BasisTerm::Acceleration => "acceleration".into(),
            BasisTerm::Coulomb(_) => "coulomb".into(),
            BasisTerm::Offset => "offset".into(),
            BasisTerm::Ripple(h) => format!("ripple:{h}"),
            BasisTerm::Cogging(h) => format!("cogging:{h}"),
        }
    }

    /// Parse a name; `coulomb_scale` (rad/s) goes into `coulomb`. `None` for an unknown name.
    pub fn parse(name: &str, coulomb_scale: f64) -> Option<Self> {
        let order = |s: &str| s.parse::<u32>().ok().filter(|h| *h >= 1);
        Some(match name {
            "current" => BasisTerm::Current,
            "velocity" => BasisTerm::Velocity,
            "acceleration" => BasisTerm::Acceleration,
            "coulomb" => BasisTerm::Coulomb(coulomb_scale),
            "offset" => BasisTerm::Offset,
            s if s.starts_with("ripple:") => BasisTerm::Ripple(order(&s[7..])?),
            s if s.starts_with("cogging:") => BasisTerm::Cogging(order(&s[8..])?),
            _ => return None,
        })
    }

    /// The accepted forms, for messages.
    pub const FORMS: &'static str =
        "current, velocity, acceleration, coulomb, offset, ripple:<h>, cogging:<h>";
}

/// The first phasor-fit line that repeats one before it: its index `i` (`lines[i] ==
/// lines[j]` for some `j < i`) and the message that names `j` (a scenario and a rig file refuse it
/// at `lines_rad_per_s[i]`: the fit's columns would be equal, a rank-deficient system).
pub fn repeated_line(lines: &[f64]) -> Option<(usize, String)> {
    (0..lines.len()).find_map(|i| {
        let j = lines[..i].iter().position(|w| *w == lines[i])?;
        Some((
            i,
            format!(
                "{} rad/s is line [{j}] again: the fit needs two or more distinct lines",
                lines[i]
            ),
        ))
    })
}

/// The estimators' regressor basis of a list of terms.
pub fn build_basis(terms: &[BasisTerm], pole_pairs: u32) -> Basis {
    let mut b = Basis {
        regressors: Vec::new(),
        pole_pairs,
    };
    for t in terms {
        b = match *t {
            BasisTerm::Current => b.with(Regressor::TorqueConstantError),
            BasisTerm::Velocity => b.with(Regressor::ViscousFriction),
            BasisTerm::Acceleration => b.with(Regressor::InertiaMismatch),
            BasisTerm::Coulomb(w) => b.with_coulomb(w),
            BasisTerm::Ripple(h) => b.with_ripple(h, pole_pairs),
            BasisTerm::Cogging(h) => b.with_cogging(h),
            BasisTerm::Offset => b.with(Regressor::Offset),
        };
    }
    b
}

/// Which outputs an oracle field reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum OracleScope {
    /// The actuator model (phase 1, the reflected torque and everything downstream).
    Actuator,
    /// The chain model (phase 2, the chain observers, the rigid baseline, Kalman).
    Chain,
    /// The sensor figures the Kalman filter assumes.
    Sensors,
}

/// The model's torque-constant field, as oracles ([`Oracle::field`]) and errors name it.
pub const TORQUE_CONSTANT_FIELD: &str = "model.actuator.torque_constant_nm_per_a";

/// A field the scenario took from the simulator's truth (`= "truth"`), for testing a
/// later stage: every output it reaches is marked as an oracle.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Oracle {
    /// The scenario field, e.g. `model.chain.inertias_kgm2`.
    pub field: String,
    /// What it reaches.
    pub scope: OracleScope,
}

/// The engineer's model of the drive and the chain (datasheet and CAD): what every
/// estimator starts from. Units SI.
///
/// With gears ([`PhysicalChain::gear_ratios`]) the chain fields here (inertias, stiffness
/// ratios, priors, ground terms) are **referred to the motor side**, the equivalent
/// gearless chain the estimators work on: with `G_i` the product of the ratios up to
/// mass `i`, coordinates `θ'_i = G_i θ_i`, inertias `J_i/G_i²`, link stiffness and
/// damping `k_l/G_l²`, `B_l/G_l²`, ground terms `/G_i²`, a torque `τ` on mass `i`
/// `τ/G_i`. [`Model::physical`] keeps the values as the engineer wrote them.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The nominal actuator `J_mo`, `k_to`.
    pub nominal: NominalActuator,
    /// Motor pole pairs (ripple regressors act on the electrical angle).
    pub pole_pairs: u32,
    /// The actuator regressor basis of phase 1 (with its own Coulomb velocity scale).
    pub basis: Vec<BasisTerm>,
    /// Inertias `J_1..J_n`, kg·m² (`[]`: the unloaded actuator). Phase 2 fits their total.
    pub inertias: Vec<f64>,
    /// `k_i / k_1` per link, motor side first (a design input; all 1 for a uniform chain).
    pub stiffness_ratios: Vec<f64>,
    /// Prior link stiffness `k_i` (datasheet), N·m/rad: the fallback when no phase
    /// identifies it, and the shapers' modes.
    pub stiffness_prior: Option<Vec<f64>>,
    /// Prior link damping `B_i`, N·m·s/rad: the fallback when no phase identifies it.
    pub damping_prior: Option<Vec<f64>>,
    /// Stiffness of each mass to the fixed frame, N·m/rad (referred; empty: none).
    pub ground_stiffness: Vec<f64>,
    /// Viscous damping of each mass to the fixed frame, N·m·s/rad (referred; empty: none).
    pub ground_damping: Vec<f64>,
    /// The chain as written, on each body's own side (gears, physical values).
    pub physical: PhysicalChain,
    /// When the drive samples the current and the velocity.
    pub timing: SampleTiming,
    /// Encoder resolution the filters assume, counts per revolution (`None`: none).
    pub encoder_counts_per_rev: Option<u64>,
    /// Current-sensor noise the filters assume, A RMS.
    pub current_noise_std: f64,
    /// The mass the main encoder sits on (0: the motor). Elsewhere only the Kalman
    /// methods run ([`Setup::encoder_place_error`]).
    pub encoder_mass: usize,
    /// Sensors besides the motor's encoder and current (`[[model.sensors.extra]]`),
    /// in the order their readings reach the estimators. Default: none.
    pub extra_sensors: Vec<SensorSpec>,
    /// Fields taken from the simulator's truth.
    pub oracles: Vec<Oracle>,
}

/// The model's chain as the engineer wrote it: each value on its own side of the gears.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PhysicalChain {
    /// Gear ratio of each link (`r > 1` a reduction; all 1 without gears).
    pub gear_ratios: Vec<f64>,
    /// `J_1..J_n`, kg·m².
    pub inertias: Vec<f64>,
    /// `k_i / k_1` of the physical links.
    pub stiffness_ratios: Vec<f64>,
    /// Prior link stiffness, N·m/rad.
    pub stiffness_prior: Option<Vec<f64>>,
    /// Prior link damping, N·m·s/rad.
    pub damping_prior: Option<Vec<f64>>,
    /// Ground stiffness per mass, N·m/rad (empty: none).
    pub ground_stiffness: Vec<f64>,
    /// Ground damping per mass, N·m·s/rad (empty: none).
    pub ground_damping: Vec<f64>,
}

impl PhysicalChain {
    /// `G_1..G_n`, the products of the gear ratios from the motor to each mass.
    pub fn cumulative_ratios(&self) -> Vec<f64> {
        let mut g = 1.0;
        self.gear_ratios
            .iter()
            .map(|r| {
                g *= r;
                g
            })
            .collect()
    }

    /// Per-link physical values (stiffness or damping, link `l` on its own side)
    /// referred to the motor: `v_l / G_l²`.
    pub fn refer_links(&self, v: &[f64]) -> Vec<f64> {
        v.iter()
            .zip(self.cumulative_ratios())
            .map(|(x, g)| x / (g * g))
            .collect()
    }

    /// The inverse of [`PhysicalChain::refer_links`]: `v'_l G_l²`.
    pub fn unrefer_links(&self, v: &[f64]) -> Vec<f64> {
        v.iter()
            .zip(self.cumulative_ratios())
            .map(|(x, g)| x * (g * g))
            .collect()
    }

    /// True when some ratio is not 1.
    pub fn is_geared(&self) -> bool {
        self.gear_ratios.iter().any(|&r| r != 1.0)
    }

    /// The factor that turns a physical value of the channel `quantity` (each body's own
    /// units) into its value referred to the motor, as the estimates are: `G_i` for mass
    /// `i`'s angle (and an encoder's `position` there), velocity, deflection (`θ_m/G_i - θ_i` physically) and its rate, and
    /// for link `l`'s twist `G_l`; `1/G_l` for link `l`'s torque, `1/G` of the loaded
    /// mass `external_mass` (1-based) for the external torque; 1 for the rest.
    pub fn referred_factor(&self, quantity: &str, external_mass: usize) -> f64 {
        let index = |rest: &str, suffixes: &[&str]| -> Option<usize> {
            suffixes
                .iter()
                .find_map(|s| rest.strip_suffix(s))
                .and_then(|i| i.parse::<usize>().ok())
        };
        if let Some(rest) = quantity.strip_prefix("mass")
            && let Some(i) = index(
                rest,
                &[
                    ".angle",
                    ".position",
                    ".velocity",
                    ".deflection",
                    ".deflection_rate",
                ],
            )
        {
            return self.ratio_of(i);
        }
        if let Some(rest) = quantity.strip_prefix("link") {
            if let Some(l) = index(rest, &[".twist"]) {
                return self.ratio_of(l);
            }
            if let Some(l) = index(rest, &[".torque"]) {
                return 1.0 / self.ratio_of(l);
            }
        }
        if quantity == "external_torque" {
            return 1.0 / self.ratio_of(external_mass);
        }
        1.0
    }

    /// `G` of body `dof` (0: the motor, 1).
    pub fn ratio_of(&self, dof: usize) -> f64 {
        if dof == 0 {
            1.0
        } else {
            self.cumulative_ratios()
                .get(dof - 1)
                .copied()
                .unwrap_or(1.0)
        }
    }
}

/// The unit an encoder's readings are logged in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleUnit {
    /// Whole encoder counts (of the encoder's own counts per revolution).
    Counts,
    /// Radians.
    Rad,
    /// Degrees.
    Deg,
    /// Revolutions.
    Rev,
}

/// A sensor besides the motor's encoder and current, as the model declares it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorSpec {
    /// An encoder on mass `mass` (1-based; 0 the motor), rad.
    Encoder {
        /// The body, 0..=n.
        mass: usize,
        /// Counts per revolution (`None`: no quantization).
        counts_per_rev: Option<u64>,
        /// The unit of its log column (`None`: the log's position unit).
        unit: Option<AngleUnit>,
    },
    /// A torque transducer on link `link` (1-based; link `l` joins mass `l-1` and `l`),
    /// reading the spring's torque `τ_l`, N·m.
    LinkTorque {
        /// The link, 1..=n.
        link: usize,
        /// Reading noise, N·m RMS (> 0; its quantization included).
        noise_std: f64,
        /// What one unit of the logged column is, N·m (1 for a column in N·m).
        scale: f64,
    },
}

impl SensorSpec {
    /// Its readings' name: `mass<i>.position` (`motor.position` on the motor) or
    /// `link<l>.torque`: the log column, and the measured channel.
    pub fn column(&self) -> String {
        match self {
            Self::Encoder { mass: 0, .. } => "motor.position".to_owned(),
            Self::Encoder { mass, .. } => format!("mass{mass}.position"),
            Self::LinkTorque { link, .. } => format!("link{link}.torque"),
        }
    }

    /// The unit of its readings once converted (rad or N·m).
    pub fn unit(&self) -> &'static str {
        match self {
            Self::Encoder { .. } => "rad",
            Self::LinkTorque { .. } => "N·m",
        }
    }

    /// The Kalman filter's measurement row for it, on the chain referred to the motor:
    /// an encoder on mass `i` reads `θ'_i/G_i`, a transducer on link `l` `G_l τ'_l`.
    pub fn fused(&self, chain: &PhysicalChain) -> FusedSensor {
        match *self {
            Self::Encoder {
                mass,
                counts_per_rev,
                ..
            } => FusedSensor::Encoder {
                dof: mass,
                noise: KalmanPlan::encoder(counts_per_rev),
                scale: 1.0 / chain.ratio_of(mass),
            },
            Self::LinkTorque {
                link, noise_std, ..
            } => FusedSensor::LinkTorque {
                link,
                noise_std,
                scale: chain.ratio_of(link),
            },
        }
    }
}

impl Model {
    /// The measured channel of the main encoder: `motor.angle`, or `mass<i>.position`
    /// when it sits on mass `i`.
    pub fn encoder_channel(&self) -> String {
        match self.encoder_mass {
            0 => "motor.angle".to_owned(),
            i => format!("mass{i}.position"),
        }
    }

    /// Number of masses.
    pub fn masses(&self) -> usize {
        self.inertias.len()
    }

    /// Sum of the inertias, kg·m².
    pub fn total_inertia(&self) -> f64 {
        self.inertias.iter().sum()
    }

    /// The chain the engineer wrote down: the inertias with the prior stiffness and
    /// damping (damping 0 without a prior); `None` without a stiffness prior.
    pub fn prior_chain(&self) -> Option<ChainParameters> {
        let stiffness = self.stiffness_prior.clone()?;
        Some(ChainParameters {
            inertias: self.inertias.clone(),
            stiffness,
            damping: self
                .damping_prior
                .clone()
                .unwrap_or_else(|| vec![0.0; self.masses()]),
        })
    }

    /// The velocity scale of the basis' Coulomb term, rad/s (0.01 without one).
    pub fn basis_coulomb_scale(&self) -> f64 {
        self.basis
            .iter()
            .find_map(|b| match b {
                BasisTerm::Coulomb(s) => Some(*s),
                _ => None,
            })
            .unwrap_or(0.01)
    }

    /// The oracle fields whose scope is in `scopes`.
    pub fn oracles_in(&self, scopes: &[OracleScope]) -> Vec<String> {
        self.oracles
            .iter()
            .filter(|o| scopes.contains(&o.scope))
            .map(|o| o.field.clone())
            .collect()
    }

    /// The oracle fields an output of `method` depends on (`identified` and `observer`:
    /// the actuator; the chain methods and fits: actuator and chain; `kalman` and
    /// `kalman_rts`: all).
    pub fn oracles_for(&self, method: &str) -> Vec<String> {
        use OracleScope::*;
        match method {
            "identified" | OBSERVER => self.oracles_in(&[Actuator]),
            m if m == Method::Kalman.as_str() || m == Method::KalmanRts.as_str() => {
                self.oracles_in(&[Actuator, Chain, Sensors])
            }
            _ => self.oracles_in(&[Actuator, Chain]),
        }
    }
}

/// The Kalman method's settings (defaults resolved against the model's sensor figures).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct KalmanPlan {
    /// Tuning.
    pub tuning: KalmanTuning,
    /// Gain.
    pub gain: GainMode,
    /// Loaded mass, 1-based (`None`: the last).
    pub external_mass: Option<usize>,
    /// `Some(skip)`: detect the torque's frequency after `skip` s and run the harmonic
    /// model at it (`torque_model = "harmonic_detect"`); `None`: `tuning` as it is.
    pub detect_frequency_after: Option<f64>,
    /// `Some(skip)`: choose the torque model and its intensity by the innovation
    /// likelihood after `skip` s (`torque_model = "likelihood"`); `None`: as given.
    pub tune_after: Option<f64>,
}

impl KalmanPlan {
    /// The encoder model of a resolution (`None`: no quantization).
    pub fn encoder(counts_per_rev: Option<u64>) -> EncoderNoise {
        EncoderNoise {
            counts_per_rev,
            ..EncoderNoise::default()
        }
    }
}

/// The estimators' own settings.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSettings {
    /// Bandwidth `g` of the main run's streaming observers, rad/s.
    pub bandwidth: f64,
    /// Differentiator of the chain observers.
    pub differentiator: Differentiator,
    /// Methods to run.
    pub methods: Vec<Method>,
    /// Settings of `kalman`.
    pub kalman: KalmanPlan,
    /// The gain of `momentum` and `momentum2`, rad/s (`None`: the rule of
    /// [`flexsense_estimators::momentum_observer::MomentumObserver::suggested_gain`]).
    pub momentum_gain: Option<f64>,
}

impl EstimatorSettings {
    /// True when `method` is selected.
    pub fn has(&self, method: Method) -> bool {
        self.methods.contains(&method)
    }
}

/// An estimation method of the main run, as `[estimators] methods` names it. Every
/// output the method produces carries its [`Method::as_str`] label (console, JSON, CSV,
/// Rerun entity paths). The reflected-torque observer always runs and is labelled
/// [`OBSERVER`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// `paper`: the chain observers of eq. 31-37.
    Paper,
    /// `rigid`: the rigid baseline (the chain taken as one body).
    Rigid,
    /// `rigid_motion`: the centroid estimate of eq. 26.
    RigidMotion,
    /// `kalman`: the Kalman external-torque estimator.
    Kalman,
    /// `kalman_rts`: its fixed-interval (Rauch-Tung-Striebel) smoother, offline.
    KalmanRts,
    /// `momentum`: the first-order generalized momentum observer on the rigid chain.
    Momentum,
    /// `momentum2`: its critically damped second-order variant.
    Momentum2,
}

/// The label of the reflected-torque observer's outputs (it always runs).
pub const OBSERVER: &str = "observer";

/// The labels of the estimates judged also against the truth passed through the
/// observers' own low-pass (`NRMSE vs Q[.]`): those whose structure includes `Q`.
pub const FILTERED_LABELS: [&str; 3] = [
    OBSERVER,
    Method::Paper.as_str(),
    Method::RigidMotion.as_str(),
];

impl Method {
    /// Every method, in the order the report lists them.
    pub const ALL: [Method; 7] = [
        Method::Paper,
        Method::Rigid,
        Method::RigidMotion,
        Method::Kalman,
        Method::KalmanRts,
        Method::Momentum,
        Method::Momentum2,
    ];

    /// The name in scenario and rig files and the label of the method's outputs.
    pub const fn as_str(self) -> &'static str {
        match self {
            Method::Paper => "paper",
            Method::Rigid => "rigid",
            Method::RigidMotion => "rigid_motion",
            Method::Kalman => "kalman",
            Method::KalmanRts => "kalman_rts",
            Method::Momentum => "momentum",
            Method::Momentum2 => "momentum2",
        }
    }

    /// True for the methods that need a chain of at least one mass (the chain observers
    /// and the Kalman filter, which model the chain's links).
    pub const fn needs_chain(self) -> bool {
        matches!(self, Method::Paper | Method::Kalman | Method::KalmanRts)
    }

    /// True for the naive baselines, drawn apart from the estimates in the recording.
    pub const fn is_baseline(self) -> bool {
        matches!(
            self,
            Method::Rigid | Method::RigidMotion | Method::Momentum | Method::Momentum2
        )
    }

    /// The names of every method, for messages.
    pub fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|m| m.as_str()).collect()
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| format!("unknown method {s:?}; known: {}", Self::names().join(", ")))
    }
}

/// The scale anchor of actuator identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnchorPlan {
    /// Nominal torque constant.
    Nominal,
    /// A known torque constant, N·m/A.
    TorqueConstant(f64),
    /// A known rotor inertia, kg·m².
    Inertia(f64),
}

/// The message when phase 1 would fit nothing: every term of `basis` is the anchor's,
/// which the fit holds fixed (`current` under a torque-constant anchor, `acceleration`
/// under an inertia anchor). `None` when some term is fitted.
pub fn nothing_to_fit(basis: &[BasisTerm], anchor: &AnchorPlan) -> Option<String> {
    let anchored = |t: &BasisTerm| match anchor {
        AnchorPlan::Nominal | AnchorPlan::TorqueConstant(_) => *t == BasisTerm::Current,
        AnchorPlan::Inertia(_) => *t == BasisTerm::Acceleration,
    };
    basis.iter().all(anchored).then(|| {
        let names: Vec<String> = basis.iter().map(|t| t.name()).collect();
        format!(
            "phase 1 would fit nothing: the basis [{}] holds only the anchor's term, which the fit keeps fixed; add the terms to fit (velocity, acceleration, coulomb, ripple:<h>, ...), or make identification.actuator known",
            names.join(", ")
        )
    })
}

/// How phase 1 (the unloaded actuator) is done.
#[derive(Debug, Clone, PartialEq)]
pub enum ActuatorSetup {
    /// The nominal model is taken as exact.
    Nominal,
    /// Known parameter variation: these regressors at these values (SI units), not fitted.
    Known {
        /// The terms.
        regressors: Vec<Regressor>,
        /// Their values.
        values: Vec<f64>,
    },
    /// Fitted to an unloaded record with the model's basis (paper eq. 15-21).
    Measured {
        /// Settling time excluded from the fit, s.
        settle: f64,
        /// Scale anchor.
        anchor: AnchorPlan,
    },
}

/// How phase 2 fits k and B (and the total inertia) to its rigid-band record.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainFitSpec {
    /// Settling time excluded from the fit, s.
    pub settle: f64,
    /// Which identified values the observers use.
    pub use_mode: Mode,
    /// `None`: time-domain fit; `Some(lines)`: phasor fit at these lines (rad/s).
    pub phasor_lines: Option<Vec<f64>>,
    /// More fits of the same record reported beside it, same meaning as `phasor_lines`
    /// (`compare` adds the other kind). The observers use the main fit.
    pub extra_fits: Vec<Option<Vec<f64>>>,
}

/// How phase 2 (stiffness and damping) is done.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainSetup {
    /// Known per-link values, motor side first.
    Known {
        /// `k_i`, N·m/rad.
        stiffness: Vec<f64>,
        /// `B_i`, N·m·s/rad.
        damping: Vec<f64>,
    },
    /// Fitted to a rigid-band record (paper eq. 24-30).
    Measured(ChainFitSpec),
    /// No phase 2: the chain observers use the model's priors.
    Prior,
}

/// Phase 2b, the full-band fit (its multisine is designed at run time from the guess and
/// the identified rotor inertia).
#[derive(Debug, Clone, PartialEq)]
pub struct FullbandSetup {
    /// Multisine period, s.
    pub period: f64,
    /// Whole periods fitted.
    pub periods: usize,
    /// Settling window, s.
    pub settle: f64,
    /// Peak current, A.
    pub peak_current: f64,
    /// Relative half-width of the lines around each resonance.
    pub resonance_span: f64,
    /// Lines per resonance.
    pub lines_per_resonance: usize,
    /// `None`: phase 2's (or the prior's) k; `Some((k, B))`: a uniform guess.
    pub guess: Option<(f64, f64)>,
    /// Uniform or per-link.
    pub parameterization: Parameterization,
    /// The main run's estimators use the full-band k, B and inertias (else phase 2's,
    /// with the full-band values only as the fallback for what phase 2 did not identify).
    pub use_for_estimators: bool,
}

impl FullbandSetup {
    /// Record length at sample period `dt`, samples.
    pub fn samples(&self, dt: f64) -> usize {
        ((self.settle + self.periods as f64 * self.period) / dt).round() as usize + 2
    }
}

/// Everything the estimators are told, for one experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Sample period of the drive, s.
    pub sample_period: f64,
    /// The model.
    pub model: Model,
    /// The estimator settings.
    pub estimators: EstimatorSettings,
    /// Phase 1.
    pub actuator: ActuatorSetup,
    /// Phase 2 (`None` for an unloaded actuator, which has no chain).
    pub chain: Option<ChainSetup>,
    /// Phase 2b.
    pub fullband: Option<FullbandSetup>,
    /// The summary's and the metrics' settling window of the main run, s.
    pub settle: f64,
}

impl Setup {
    /// With the main encoder off the motor, what cannot run: the identification
    /// phases and the full-band fit read the motor's angle, so each must be given
    /// (`known`); `None` when the encoder is on the motor or nothing needs it. The
    /// field and the reason.
    pub fn encoder_place_error(&self) -> Option<(&'static str, String)> {
        let m = self.model.encoder_mass;
        if m == 0 {
            return None;
        }
        let why = format!(
            "the main encoder sits on mass {m} (model.sensors.encoder_mass), and this phase needs the motor's angle"
        );
        if matches!(self.actuator, ActuatorSetup::Measured { .. }) {
            return Some((
                "identification.actuator",
                format!("{why}: make it known (identification.actuator.known)"),
            ));
        }
        if matches!(self.chain, Some(ChainSetup::Measured(_))) {
            return Some((
                "identification.chain",
                format!("{why}: make it known (identification.chain.known)"),
            ));
        }
        if self.fullband.is_some() {
            return Some((
                "identification.fullband",
                format!("{why}: remove the section"),
            ));
        }
        None
    }

    /// The mass the estimators put the external torque on, 1-based (the Kalman plan's,
    /// else the last).
    pub fn external_mass(&self) -> usize {
        self.estimators
            .kalman
            .external_mass
            .unwrap_or(self.model.masses())
    }
}
