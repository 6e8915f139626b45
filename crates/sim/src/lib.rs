//! flexsense-sim: the plant simulator (ground truth for flexsense).
#![allow(missing_docs)] // removed once the crate is filled in

pub mod params;
pub mod sample;
pub mod sensors;
pub mod signal;
