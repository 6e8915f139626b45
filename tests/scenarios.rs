//! Every shipped scenario runs and meets its `[expect]` bounds: one test per
//! file, so a failure names the scenario. A bound is a regression test: it
//! fails when an estimator gets worse on that experiment.
//!
//! The bounds themselves are checked too, so that they bite: each sits within 2× of
//! the value it bounds (or at the stated floor [`FLOOR`] where the value is at
//! numerical precision), and no NRMSE bound sits at or above the NRMSE of the
//! signal's zero baseline (an estimate of constant zero must fail it).

use std::path::{Path, PathBuf};

use flexsense::metrics::{Bound, Metric};
use flexsense::scenario::{self, convert};
use flexsense::simulated;

fn scenario_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

fn check(name: &str) {
    let path = scenario_dir().join(format!("{name}.toml"));
    let s = scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let plan = convert::plan(&s, None).unwrap_or_else(|e| panic!("{e}"));
    let outcome =
        simulated::execute(&plan, &mut |_, _| {}).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    assert!(
        !outcome.expectations.is_empty(),
        "{name}: a shipped scenario must carry [expect] bounds"
    );
    let failed: Vec<String> = outcome
        .expectations
        .iter()
        .filter(|e| !e.pass)
        .map(|e| format!("{} = {:?} > {}", e.bound, e.value, e.limit))
        .collect();
    assert!(failed.is_empty(), "{name}: bounds failed: {failed:#?}");
    let loose = loose_bounds(&outcome);
    assert!(
        loose.is_empty(),
        "{name}: bounds that do not bite: {loose:#?}"
    );
}

/// The floor of a dimensionless bound whose value is at numerical precision.
const FLOOR: f64 = 1e-4;

/// Every bound of a run that does not bite: above 2× its value (a dimensionless one may
/// sit at [`FLOOR`]), or, for an NRMSE, at or above 1 or the NRMSE of the signal's zero
/// baseline (1 against the lagged truth), whichever is lower, or, for an impulse
/// error, at or above 1 (the zero estimate's).
fn loose_bounds(outcome: &simulated::Outcome) -> Vec<String> {
    let mut out = Vec::new();
    for e in &outcome.expectations {
        let v = e.value.unwrap_or(f64::NAN);
        if e.limit > 2.0 * v && e.limit > FLOOR {
            out.push(format!(
                "{}: limit {} > 2 × measured {v:e}",
                e.bound, e.limit
            ));
        }
        let b = Bound::parse(&e.bound).expect("parsed at validation");
        // The estimate 0 has an impulse error of 1 on every impact.
        if b.metric == Metric::ImpulseError && e.limit >= 1.0 {
            out.push(format!(
                "{}: limit {} is not below the zero estimate's impulse error 1",
                e.bound, e.limit
            ));
        }
        if b.metric == Metric::Nrmse {
            let s = outcome
                .signals
                .iter()
                .find(|s| s.name == b.quantity && s.method == b.method)
                .expect("the bound's signal");
            let base = s.baseline_nrmse.unwrap_or(f64::NAN);
            // At or above 1 an estimate no better than the truth's own size passes; above
            // the zero baseline's NRMSE, the estimate 0 itself passes.
            if e.limit >= base.min(1.0) || base.is_nan() {
                out.push(format!(
                    "{}: limit {} is not below the zero baseline's NRMSE {base}",
                    e.bound, e.limit
                ));
            }
        }
    }
    out
}

macro_rules! scenario_tests {
    ($($name:ident),* $(,)?) => {
        $( #[test] fn $name() { check(stringify!($name)); } )*
        const LISTED: &[&str] = &[$(stringify!($name)),*];
    };
}

scenario_tests!(
    contact_lever_exact,
    contact_lever_rapier,
    fullband_five_mass,
    geared_joint,
    kalman_half_first_mode,
    lab_torque_contact,
    lab_torque_noise,
    lab_torque_pulses,
    lab_torque_sine,
    lab_torque_sines_exact_kt,
    lab_torque_step,
    logs_demo,
    one_mass_sanity,
    paper_iva_rigid_motion,
    paper_ivb_stiffness,
    paper_ivc_flexible_motion,
    paper_ivd_external_torque,
    paper_ivd_external_torque_4rad,
    paper_ivd_external_torque_oracle,
    paper_ivd_printed_damping,
    sensors_coarse,
    sensors_ideal,
    sensors_lab,
    sensors_lab_fullband,
    sensors_lab_oracle,
    ten_mass_chain,
);

/// A scenario added to `scenarios/` without a test here fails this test.
#[test]
fn every_shipped_scenario_has_a_test() {
    let mut shipped: Vec<String> = std::fs::read_dir(scenario_dir())
        .expect("scenarios/ exists")
        .filter_map(|e| {
            let p = e.ok()?.path();
            let stem = p.file_stem()?.to_string_lossy().into_owned();
            (p.extension()? == "toml").then_some(stem)
        })
        .collect();
    shipped.sort();
    let mut listed: Vec<String> = LISTED.iter().map(|s| s.to_string()).collect();
    listed.sort();
    assert_eq!(
        shipped, listed,
        "scenarios/ and the tests in tests/scenarios.rs differ"
    );
}
