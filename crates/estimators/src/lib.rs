//! flexsense-estimators: sensorless torque estimation for flexible chains (crate docs being written).

pub mod actuator_identification;
pub mod disturbance_observer;
pub mod error;
pub mod external_torque;
pub mod filters;
pub mod fit;
pub mod flexible_motion_observer;
pub mod pipeline;
pub mod reflected_torque_observer;
pub mod rigid_motion;
pub mod sample;
pub mod stiffness_identification;

pub use error::EstimatorError;
