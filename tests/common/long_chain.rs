//! `tests/data/sweep_small.toml` (ripple, Coulomb friction, `lab` sensors, phases
//! known) with `n` equal masses, a plain sine input and no bounds: the chain of the run
//! path's benchmark (`benches/run.rs`) and of the long-chain tests (`tests/bounded.rs`).
//! A ZVD shaper at every mode would be a FIR as long as the modes' periods together
//! (12 000 taps at n = 10), which is not what they measure.

use std::path::PathBuf;

/// The scenario's path (for its errors) and its text with `n` masses.
pub fn sweep_small_with_masses(n: usize) -> (PathBuf, String) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/sweep_small.toml");
    let list = |v: &str| vec![v; n].join(", ");
    let text = std::fs::read_to_string(&path)
        .expect("tests/data/sweep_small.toml")
        .replace(
            "inertias_kgm2 = [5.1529e-4, 5.1529e-4, 6.1927e-4]",
            &format!("inertias_kgm2 = [{}]", list("5.1529e-4")),
        )
        .replace(
            "inertias_kgm2 = [5.2508e-4, 5.0498e-4, 6.3475e-4]",
            &format!("inertias_kgm2 = [{}]", list("5.2508e-4")),
        )
        .replace("mass = 3", &format!("mass = {n}"))
        .replace(
            "input = { kind = \"shaped\", shaper = \"zvd\", signal = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 1.3 } }",
            "input = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 1.3 }",
        )
        .replace("\"external_torque.rigid.nrmse\" = 0.75", "");
    (path, text)
}
