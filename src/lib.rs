//! flexsense runner: scenario files → simulator + estimators → metrics → reports and Rerun.
//!
//! The binary (`src/main.rs`) is a thin clap front end over this library, so
//! the regression tests in `tests/` can drive the same code.

pub mod scenario;
pub mod channels;
pub mod recording;
pub mod metrics;
pub mod experiment;
pub mod report;
