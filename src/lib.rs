//! flexsense runner: scenario files → simulator + estimators → metrics → reports and Rerun.
//!
//! The binary (`src/main.rs`) is a thin clap front end over this library, so
//! the regression tests in `tests/` can drive the same code.

// ScenarioError carries the file, line, column, field path and hint; errors are
// cold, one per run, so their size does not matter.
#![allow(clippy::result_large_err)]

pub mod channels;
pub mod compare;
pub mod defaults;
pub mod diagnostics;
pub mod estimate;
pub mod estimation;
pub mod estimators_section;
pub mod files;
pub mod limits;
pub mod logs;
pub mod metrics;
pub mod model_section;
pub mod online;
pub mod recording;
pub mod report;
pub mod rig;
pub mod scenario;
pub mod setup;
pub mod simulated;
pub mod sweep;
pub mod table;
pub mod truth_channels;
