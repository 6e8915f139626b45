//! The runner's data model of one run: named time series from the truth, the
//! measurements and every estimator, plus the identification reports.
//!
//! Every sink reads this one structure: the summary table and the JSON
//! report ([`crate::metrics`]), the CSV files, and the Rerun recording. A
//! quantity is a dotted path (`mass2.angle`, `external_torque`); its sources
//! are the truth, the drive's measurement, and one estimate per method.

/// Where a series comes from.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Source {
    /// The simulator's ground truth.
    Truth,
    /// The ground truth passed through the same low-pass `Q` the estimator applies
    /// (the fair reference for a filtered estimate).
    TruthFiltered,
    /// What the drive measured.
    Measured,
    /// An estimate, by method name (`observer`, `paper`, `rigid`, `kalman`, ...).
    Estimate(String),
}

impl Source {
    /// The label used in CSV column names and Rerun entity paths.
    pub fn label(&self) -> &str {
        match self {
            Source::Truth => "truth",
            Source::TruthFiltered => "truth_filtered",
            Source::Measured => "measured",
            Source::Estimate(m) => m,
        }
    }
}

/// One time series, sampled at [`RunData::time`].
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Dotted quantity path: `motor.angle`, `motor.velocity`, `motor.current`,
    /// `mass<i>.angle`, `mass<i>.velocity` (i from 1), `reflected_torque`,
    /// `external_torque` (sum over the masses), ...
    pub quantity: String,
    /// Where it comes from.
    pub source: Source,
    /// SI unit, for labels (`rad`, `rad/s`, `A`, `N·m`).
    pub unit: &'static str,
    /// One value per sample.
    pub values: Vec<f64>,
}

/// A consumer of series chunk by chunk (a live recording): each call gets consecutive
/// samples' times and their channels.
pub type SeriesSink<'a> = dyn FnMut(&[f64], &[Channel]) -> anyhow::Result<()> + 'a;

/// A text report (identification results, run summary), markdown.
#[derive(Debug, Clone, PartialEq)]
pub struct TextReport {
    /// Title, also the Rerun entity name under `reports/`.
    pub title: String,
    /// Markdown body.
    pub markdown: String,
}

/// The shape of a [`BodyTrack`], in the body's own frame, m: the simulator's own type.
pub use flexsense_sim::BodyShape;

/// The world poses of one body of a physics engine's scene (the rapier engine: the motor,
/// the masses, the lever, the obstacle), one per sample of [`RunData::time`]. The engine's
/// frame: the chain axis is world +z.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyTrack {
    /// Entity name: `motor`, `mass<i>`, `lever`, `obstacle`.
    pub name: String,
    /// Its shape.
    pub shape: BodyShape,
    /// Position of the shape's centre at each sample, m.
    pub translations: Vec<[f64; 3]>,
    /// Orientation at each sample, unit quaternion `[x, y, z, w]`.
    pub rotations: Vec<[f64; 4]>,
}

/// The contact points the engine solved in `[t_k, t_{k+1})`, for each sample `k` of
/// [`RunData::time`] (empty lists while not touching).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ContactTrack {
    /// Contact points per sample, world frame (the engine's), m.
    pub points: Vec<Vec<[f64; 3]>>,
    /// The normal force of each point (N, ≥ 0), same layout as `points`.
    pub forces: Vec<Vec<f64>>,
}

impl ContactTrack {
    /// Number of samples with at least one contact point.
    pub fn touching_samples(&self) -> usize {
        self.points.iter().filter(|p| !p.is_empty()).count()
    }
}

/// Everything one run produced, for the sinks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunData {
    /// Scenario name.
    pub scenario: String,
    /// Sample times, s (the `sim_time` timeline).
    pub time: Vec<f64>,
    /// Inertia of each mass `J_1..J_n`, kg·m² (for the 3D view's disk sizes).
    pub inertias: Vec<f64>,
    /// Motor inertia, kg·m².
    pub motor_inertia: f64,
    /// All series.
    pub channels: Vec<Channel>,
    /// Identification and summary reports.
    pub reports: Vec<TextReport>,
    /// The methods whose estimates carry exactly the low-pass of the
    /// [`Source::TruthFiltered`] channels (their `nrmse_filtered` is meaningful).
    pub filtered_for: Vec<String>,
    /// The methods whose estimates depend on an oracle (a model field the scenario took
    /// from the simulator's truth), with those fields: the sinks mark them
    /// ([`RunData::label`]).
    pub oracle_methods: Vec<(String, Vec<String>)>,
    /// The physics engine's bodies (rapier engine only; empty otherwise).
    pub bodies: Vec<BodyTrack>,
    /// The engine's contact points (rapier engine with a contact only; empty otherwise).
    pub contacts: ContactTrack,
}

impl RunData {
    /// The channel of `quantity` from `source`, if present.
    pub fn channel(&self, quantity: &str, source: &Source) -> Option<&Channel> {
        self.channels
            .iter()
            .find(|c| c.quantity == quantity && &c.source == source)
    }

    /// The distinct quantities, in first-seen order.
    pub fn quantities(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        for c in &self.channels {
            if !out.contains(&c.quantity.as_str()) {
                out.push(&c.quantity);
            }
        }
        out
    }

    /// The estimate methods present, in first-seen order.
    pub fn methods(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        for c in &self.channels {
            if let Source::Estimate(m) = &c.source
                && !out.contains(&m.as_str())
            {
                out.push(m);
            }
        }
        out
    }

    /// Number of masses `n`.
    pub fn masses(&self) -> usize {
        self.inertias.len()
    }

    /// The oracle fields `method`'s estimates depend on (empty: none).
    pub fn oracle_fields(&self, method: &str) -> &[String] {
        self.oracle_methods
            .iter()
            .find(|(m, _)| m == method)
            .map_or(&[], |(_, f)| f.as_slice())
    }

    /// The label of a source in CSV column names and Rerun entity paths: [`Source::label`],
    /// with `_oracle` appended for an estimate that depends on an oracle.
    pub fn label(&self, source: &Source) -> String {
        match source {
            Source::Estimate(m) if !self.oracle_fields(m).is_empty() => format!("{m}_oracle"),
            s => s.label().to_owned(),
        }
    }
}

/// A phase of an experiment: the two offline identification phases, the full-band fit's
/// excitation and the main run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Phase 1, the unloaded actuator (`actuator`).
    Actuator,
    /// Phase 2, the rigid-band excitation (`chain`).
    Chain,
    /// The full-band multisine (`fullband`).
    Fullband,
    /// The main run (`run`).
    Run,
}

impl Phase {
    /// Every phase, in the order an experiment runs them.
    pub const ALL: [Phase; 4] = [Phase::Actuator, Phase::Chain, Phase::Fullband, Phase::Run];

    /// The phase's name in `identification.csv`, messages and scenario sections.
    pub const fn as_str(self) -> &'static str {
        match self {
            Phase::Actuator => "actuator",
            Phase::Chain => "chain",
            Phase::Fullband => "fullband",
            Phase::Run => "run",
        }
    }

    /// The log file of the phase next to a rig file (`None`: a rig file has no full-band
    /// phase).
    pub const fn log_file(self) -> Option<&'static str> {
        match self {
            Phase::Actuator => Some("unloaded.csv"),
            Phase::Chain => Some("rigid.csv"),
            Phase::Fullband => None,
            Phase::Run => Some("run.csv"),
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Phase {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|p| p.as_str()).collect();
                format!("unknown phase {s:?}; known: {}", names.join(", "))
            })
    }
}

/// A record of one offline phase (or the main run) as the drive measured it, for
/// `identification.csv` and exported logs.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseRecord {
    /// Which phase.
    pub phase: Phase,
    /// Sample times, s.
    pub time: Vec<f64>,
    /// Measured current, A.
    pub current: Vec<f64>,
    /// Measured angle, rad.
    pub angle: Vec<f64>,
    /// Measured velocity, rad/s.
    pub velocity: Vec<f64>,
    /// The model's extra sensors' readings (rad, N·m), one column per sensor in
    /// [`crate::setup::Model::extra_sensors`]' order (the main run only; empty elsewhere).
    pub sensors: Vec<Vec<f64>>,
}

impl PhaseRecord {
    /// A record of `phase` without samples (a run not kept, or logs without it).
    pub fn empty(phase: Phase) -> Self {
        Self {
            phase,
            time: Vec::new(),
            current: Vec::new(),
            angle: Vec::new(),
            velocity: Vec::new(),
            sensors: Vec::new(),
        }
    }
}
