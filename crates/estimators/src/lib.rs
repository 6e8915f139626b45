//! flexsense-estimators: sensorless torque estimation for a motor driving a
//! flexible chain of `n` lumped inertias, from what a real drive measures —
//! the motor **current**, **encoder angle** and **velocity** at the control
//! rate — plus the nominal actuator parameters, the model's inertias `J_1..J_n`
//! (their shape; the rigid-band fit identifies their total) and the sample
//! period. It never sees ground truth and does not depend on the simulator: the
//! same code runs on logs from a real rig.
//!
//! # Primer: types and the paper's equations
//!
//! | step | type (module) | paper | kind |
//! |---|---|---|---|
//! | timing | [`sample::SampleAligner`] | — | streaming |
//! | filters | [`filters::LowPass`] `Q = g/(s+g)`, [`filters::LowPassDerivative`] `Q[s·x]`, [`filters::Compliance`] `1/(Bs+k)`, [`filters::TrapezoidalIntegrator`], [`filters::Differentiator`], [`filters::SavitzkyGolay`] | — | streaming / offline |
//! | 1 | [`disturbance_observer::DisturbanceObserver`] | eq. 8/13 | streaming |
//! | 2 | [`actuator_identification::ActuatorIdentification`] → [`actuator_identification::ActuatorReport`] | eq. 15-21 | offline |
//! | 3 | [`reflected_torque_observer::ReflectedTorqueObserver`] | eq. 22/23 | streaming |
//! | 4 | [`rigid_motion::RigidMotion`] | eq. 24-26 | offline |
//! | 5 | [`stiffness_identification::StiffnessIdentification`] → [`stiffness_identification::StiffnessReport`], [`stiffness_identification::compliance_factor`] | eq. 27-30 | offline |
//! | 6 | [`flexible_motion_observer::FlexibleMotionObserver`], [`flexible_motion_observer::observe_offline`] | eq. 31-36 | streaming / offline |
//! | 7 | [`external_torque::chain_external_torque`], [`external_torque::RigidBaseline`] | eq. 37, baseline | streaming |
//! | all | [`pipeline::Pipeline`] (steps 1, 3, 6, 7) | Fig. 3 | streaming |
//! | baseline | [`momentum_observer::MomentumObserver`] (generalized momentum observer on the rigid chain, 1st/2nd order) | — | streaming |
//! | beyond | [`kalman::KalmanEstimator`], tuned by [`kalman_tuning::tune_by_likelihood`] | — | streaming / offline |
//! | fits | [`fit::least_squares`] → [`fit::LeastSquaresReport`] | eq. 21, 30 | offline |
//!
//! Every streaming estimator has `step(&mut self, sample) -> estimate`,
//! allocates nothing per sample and has `reset()`. Every offline fit returns a
//! report (values, standard errors, condition number, numerical rank,
//! residual RMS), never a bare array; bad data or settings are an
//! [`EstimatorError`], never a panic.
//!
//! # Sign convention
//!
//! The crate uses Ohnishi's disturbance, positive when it opposes the motor:
//!
//! ```text
//! τ_dis ≜ k_to i_m - J_mo θ̈_m = τ_ref + τ_par        (the paper's d = -τ_dis)
//! τ_par = ΔJ θ̈_m + τ_f(θ̇_m) - (τ_m - k_to i_m)       (actuator-only part, ΔJ = J_m - J_mo)
//! τ_ref = τ_1 = k_1 (θ_m - θ_1) + B_1 (θ̇_m - θ̇_1)     (link 1 torque)
//! Σ J_i θ̈_i = τ_ref + Σ τ_ext,i                       (paper eq. 2)
//! ```
//!
//! so the paper's eq. 14 `τ̂_ref = -d̂ - (...)` reads `τ̂_ref = τ̂_dis - τ̂_par` here.
//!
//! # Timing
//!
//! Sample `k` is taken at `t_k = k·dt`; the current reading is the current held
//! over `[t_k, t_{k+1})`; velocity by default is the backward difference (half a
//! sample late). The [`sample::SampleAligner`] maps the stream onto values at
//! `t_{k-1}` for which the discrete motor equation holds exactly, and every
//! filter is discretized exactly for piecewise-linear inputs (no half-sample
//! delay). So **every streaming output at sample `k` refers to `t_{k-1}`**: one
//! sample of latency, stated rather than hidden. A half-sample mismatch costs
//! tens of percent in the stiffness fit (docs/DESIGN.md §3 step 5); this is why.
//!
//! # Where this departs from the paper
//!
//! - Regressors of the identification pass through the same `Q` as the
//!   disturbance estimate (eq. 19 as printed regresses a filtered signal on
//!   unfiltered ones).
//! - The torque constant, inertia and friction of the unloaded actuator are
//!   known only up to one scale; the paper's `H` (eq. 20) is rank-deficient.
//!   The fit takes an explicit [`actuator_identification::Anchor`] and refuses
//!   the unanchored problem, naming the dependent columns. Every torque
//!   downstream (`τ̂_ref`, `k`, `B`, `τ̂_ext`) is in the anchor's unit.
//! - Eq. 26 estimates the inertia-weighted centroid, not `θ_1`; eq. 30 then
//!   returns `k/C`, `C ≈ 1.614` for Table I. [`stiffness_identification::Mode`]
//!   offers both the printed and the corrected form.
//! - The chain's differentiator lag is carried consistently, stage by stage,
//!   and each output's lag is documented and available as a reference filter.
//!
//! # What it does not do (yet)
//!
//! - No output-error (time-domain simulation) fit of `k, B`: the full-band
//!   fit is a driving-point impedance fit at multisine lines.
//! - No online frequency tracking: the Kalman filter's harmonic model takes a
//!   given frequency, or one found offline in a whole record
//!   ([`kalman::KalmanEstimator::filter_detecting_frequency`], for a
//!   stationary periodic torque).
//! - The paper's observer chain on an accurate, light `B` amplifies current
//!   noise that a too-high `B` happened to filter (measured at the `lab`
//!   preset: 165 % against 19 % external-torque NRMSE) with the causal
//!   differentiator; offline, a Savitzky-Golay window placed at the first
//!   mode ([`filters::SavitzkyGolay::half_window_for_cutoff`]) brings it to
//!   3.6 % (the runner's `lab_torque_sine` scenario). There is no causal
//!   design that does as well: a lower `g_d` trades the noise for lag.
//! - External torques on intermediate masses are not separable: only their sum
//!   acts on the chain as the estimator models it (on the last mass).
//! - No nonlinear parameters are fitted (the Coulomb velocity scale is given).
//!
//! # Limitations worth knowing
//!
//! - The chain inverts the dynamics: its gain grows like `(J ω²/k)^i`, so
//!   its differentiator bandwidth `g_d` trades lag (`2/g_d` per stage) against
//!   amplification of high-frequency model error and noise. On the Table I
//!   chain, noise-free, g_d = 600 rad/s gave 3-4 % external-torque NRMSE at
//!   2-4 rad/s; g_d = 3000 gave 17 %.
//! - Least-squares standard errors assume white residuals; residuals of
//!   filtered signals are correlated, so treat them as lower bounds.
//! - The rigid-band stiffness fit carries a dynamic error of order
//!   `(ω/ω_1)²` (≈ 0.02-0.05 % at 2 rad/s for Table I); `B` is a
//!   thousandth of the rigid-band signal, so it is fitted after a band limit
//!   that removes modal content (within ~2 % on Table I, noise-free).
//! - The streaming observers assume the drive at rest, in equilibrium, before
//!   the first sample (filters prime on the first values).
//!
//! # Speed
//!
//! `cargo bench -p flexsense-estimators` (DOB + reflected torque with inertia,
//! viscous, Coulomb and one ripple harmonic + chain + external torque + rigid
//! baseline), on the shared 2-core development machine under load: **78 ns
//! per sample for n = 3, 234 ns for n = 10**. Zero allocations per sample
//! (checked by `tests/estimators_alloc.rs` with a counting allocator).
//!
//! # Example
//!
//! Identify a (here synthetic, nominal) actuator, then run the pipeline:
//!
//! ```
//! use flexsense_estimators::actuator_identification::{ActuatorIdentification, Basis};
//! use flexsense_estimators::disturbance_observer::ObserverConfig;
//! use flexsense_estimators::filters::Differentiator;
//! use flexsense_estimators::flexible_motion_observer::ChainParameters;
//! use flexsense_estimators::pipeline::{Pipeline, PipelineConfig};
//! use flexsense_estimators::sample::MeasuredSample;
//!
//! let dt = 1e-4;
//! let obs = ObserverConfig::paper(dt); // Table I actuator, g = 100 rad/s
//! // An unloaded motor that is exactly nominal plus viscous friction 1e-5:
//! // θ̈ = (k_to i - B θ̇)/J, integrated in the aligned discrete form.
//! let (j, kt, b) = (obs.nominal.inertia, obs.nominal.torque_constant, 1e-5);
//! let (mut th, mut v, mut rec) = (0.0f64, 0.0f64, Vec::new());
//! for k in 0..20_000 {
//!     let i = 0.05 * (20.0 * k as f64 * dt).sin();
//!     rec.push(MeasuredSample { current: i, angle: th, velocity: v });
//!     let acc = (kt * i - b * v) / j;
//!     v += acc * dt;
//!     th += v * dt;
//! }
//! let report = ActuatorIdentification::new(obs, Basis::paper()).identify(&rec)?;
//! assert!(report.fit.rank == 2); // ΔJ and B_m free, Δk_t anchored at 0
//! println!("{report}");
//!
//! let chain = ChainParameters::uniform(vec![5.1529e-4, 5.1529e-4, 6.1927e-4], 1.5465, 8.433e-4);
//! let mut p = Pipeline::new(
//!     PipelineConfig { observer: obs, chain, differentiator: Differentiator::Filtered { bandwidth: 600.0 } },
//!     &report,
//! )?;
//! for s in &rec {
//!     let e = p.step(s); // refers to the previous sample instant
//!     assert!(e.external_torque.is_finite() && e.chain.angles.len() == 3);
//! }
//! # Ok::<(), flexsense_estimators::EstimatorError>(())
//! ```
//!
//! # Beyond the paper
//!
//! For comparison on the same data (docs/DESIGN.md §3):
//! - [`kalman::KalmanEstimator`]: external torque and every mass's angle and
//!   velocity from one linear Kalman filter on the whole drive (identified
//!   actuator, known inertias, identified `k`, `B`), the external torque a
//!   random walk, a constant-rate or a harmonic state (at a given frequency,
//!   or at one detected in the record); steady-state gain from the Riccati
//!   equation (streaming) or time-varying (short records); no
//!   differentiators, no latency; tuned from the record by its innovation
//!   likelihood ([`kalman_tuning`]); a fixed-interval smoother for whole
//!   records ([`kalman::KalmanEstimator::smooth`]). It fuses every sensor it
//!   is given ([`kalman::FusedSensor`]: encoders on any body, link torque
//!   transducers, one measurement row each) and models known ground stiffness
//!   and damping; a geared chain is given to it referred to the motor.
//! - [`momentum_observer::MomentumObserver`]: the generalized momentum
//!   observer on the rigid chain, first and second order, the robotics
//!   baseline, gain from the model's first mode.
//! - [`fullband_identification::FullbandIdentification`]: `k`, `B` (uniform
//!   or per link) from the driving-point impedance `τ_ref/θ_m` at the lines of
//!   a periodic multisine ([`fullband_identification::ExcitationDesign`]),
//!   Levenberg-Marquardt on log-parameters, with standard errors; needs no
//!   rigid assumption and has no integration drift; phasors of differenced
//!   signals, so the motor's creeping does not leak onto the lines.
//! - [`stiffness_identification`] also fits the rigid band by phasors at the
//!   excitation lines (drift-free under noise, where the time-domain double
//!   integral drifts like `T^{3/2}`).

pub mod actuator_identification;
pub mod disturbance_observer;
pub mod error;
pub mod external_torque;
pub mod filters;
pub mod fit;
pub mod flexible_motion_observer;
pub mod fullband_identification;
pub mod kalman;
pub mod kalman_tuning;
pub mod momentum_observer;
pub mod pipeline;
pub mod reflected_torque_observer;
pub mod rigid_motion;
pub mod sample;
pub mod stiffness_identification;

pub use error::EstimatorError;
