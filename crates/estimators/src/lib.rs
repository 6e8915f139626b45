//! flexsense-estimators: sensorless torque estimation for flexible chains (crate docs being written).

pub mod actuator_identification;
pub mod disturbance_observer;
pub mod error;
pub mod filters;
pub mod fit;
pub mod reflected_torque_observer;
pub mod sample;

pub use error::EstimatorError;
