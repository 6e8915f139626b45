//! flexsense-sim: the plant simulator (ground truth for flexsense).
#![allow(missing_docs)] // removed once the crate is filled in

pub mod config;
pub mod engine;
pub mod error;
pub mod modal;
pub mod params;
mod plant;
pub mod record;
pub mod sample;
pub mod sensors;
pub mod signal;
pub mod simulator;

pub use config::{ContactStop, EngineChoice, ExternalTorque, InitialState, SimConfig, StopSide};
pub use engine::{Engine, EngineKind};
pub use error::SimError;
pub use modal::{Mode, Modes, modal_analysis};
pub use params::*;
pub use record::Record;
pub use sample::{ActuatorTruth, Measured, Sample, Truth};
pub use signal::Signal;
pub use simulator::Simulator;
