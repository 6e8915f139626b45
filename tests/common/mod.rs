//! Shared plant and metric helpers for the `estimators_*` end-to-end tests, and the
//! `estimate` command line on the shipped logs.
// Each test file uses a different subset of the helpers.
#![allow(dead_code)]

pub mod plant;

/// The arguments of `flexsense estimate --no-rerun` on the shipped rig file and phase logs
/// of `scenarios/logs/`, with `run` as the main run's log.
pub fn estimate_shipped_logs(run: &std::path::Path) -> Vec<std::ffi::OsString> {
    let logs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/logs");
    let mut args: Vec<std::ffi::OsString> =
        ["estimate", "--no-rerun", "--rig"].map(Into::into).into();
    args.push(logs.join("rig.toml").into());
    args.push("--unloaded".into());
    args.push(logs.join("unloaded.csv").into());
    args.push("--rigid".into());
    args.push(logs.join("rigid.csv").into());
    args.push("--run".into());
    args.push(run.into());
    args
}
