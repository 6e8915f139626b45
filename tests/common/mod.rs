//! Shared plant and metric helpers for the `estimators_*` end-to-end tests.
// Each test file uses a different subset of the helpers.
#![allow(dead_code)]

pub mod plant;
