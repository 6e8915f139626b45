//! Declared maxima: what the workbench accepts before it allocates, and what happens
//! past each (a located refusal naming the field or file, never an abort). The README's
//! "Limits" section lists the same values.
//!
//! - chains: at most [`flexsense_sim::MAX_MASSES`] masses; plants no faster than
//!   [`flexsense_sim::MAX_RATE`] rad/s, and so are the models (`model_section`); at most 10 000 integrator or rapier substeps per
//!   sample (checked by the simulator's validation, before any eigenvalue problem);
//! - memory: a run's samples times [`bytes_per_sample`] must fit under the memory limit
//!   ([`memory_limit`], 8 GiB unless `--memory-limit` says otherwise); `validate` checks
//!   it for the identification phases (their fits keep every sample) and a main run judged
//!   sample by sample ([`BOUNDED_RUN_BYTES`], where its methods allow), and a command that
//!   keeps the main run (a recording, `--csv`, `--export-logs`) checks it for every sample;
//! - input files (scenarios, rig files, logs, CSV signals): regular files of at most
//!   [`MAX_FILE_BYTES`];
//! - a Savitzky-Golay window of at most [`MAX_SG_WINDOW`] samples, and no longer than the run;
//! - a sweep of at most [`MAX_SWEEP_RUNS`] runs.

use std::sync::atomic::{AtomicU64, Ordering};

/// The memory limit unless the command line sets one: 8 GiB.
pub const DEFAULT_MEMORY_LIMIT: u64 = 8 << 30;

/// Largest input file read, bytes (1 GiB: a 10 kHz log of a day is about 3 GB, so split
/// such logs).
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Longest Savitzky-Golay window, samples.
pub const MAX_SG_WINDOW: usize = 10_001;

/// Most runs of one sweep.
pub const MAX_SWEEP_RUNS: u64 = 1_000_000;

static MEMORY_LIMIT: AtomicU64 = AtomicU64::new(DEFAULT_MEMORY_LIMIT);

/// The memory a run may plan to use, bytes.
pub fn memory_limit() -> u64 {
    MEMORY_LIMIT.load(Ordering::Relaxed)
}

/// Set the memory limit for the rest of the process (`--memory-limit`).
pub fn set_memory_limit(bytes: u64) {
    MEMORY_LIMIT.store(bytes, Ordering::Relaxed);
}

/// Peak memory per control sample of a run with `masses` masses, bytes: the measured
/// figure with a margin (a simulated 3-mass run peaks near 1.5 kB per sample with its
/// truth channels, a 10-mass run near 2.5 kB; `estimate` on logs about half).
pub fn bytes_per_sample(masses: usize) -> u64 {
    2000 + 200 * masses as u64
}

/// The memory of a main run judged sample by sample (`simulated::execute_bounded`),
/// whatever its length, bytes: a chunk of samples, the estimators, and the samples kept
/// near impacts (at most [`crate::metrics::IMPULSE_BUDGET`] per external torque
/// estimate); measured below 110 MB in all for a 3-mass run with its identification
/// phases, so 256 MiB with the margin.
pub const BOUNDED_RUN_BYTES: u64 = 256 << 20;

/// `GiB` for messages: one decimal, or three significant digits below 1 GiB (a limit of
/// 0.12 GiB does not read "0.1 GiB").
pub fn gib(bytes: u64) -> String {
    let g = bytes as f64 / (1u64 << 30) as f64;
    if g < 1.0 && g > 0.0 {
        format!(
            "{:.*} GiB",
            (2 - g.log10().floor() as i32).max(0) as usize,
            g
        )
    } else {
        format!("{g:.1} GiB")
    }
}

/// Refuse a file that is not a regular file or is larger than [`MAX_FILE_BYTES`]
/// (`/dev/zero`, a FIFO, a 40 GB dump) before reading it; the message names the file.
pub fn check_input_file(path: &std::path::Path) -> Result<(), String> {
    let meta =
        std::fs::metadata(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    if !meta.is_file() {
        return Err(format!("{} is not a regular file", path.display()));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{} is {}: at most {} is read (split the file)",
            path.display(),
            gib(meta.len()),
            gib(MAX_FILE_BYTES)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_and_missing_files_are_refused_before_reading() {
        assert!(
            check_input_file(std::path::Path::new("/dev/zero"))
                .unwrap_err()
                .contains("not a regular file")
        );
        assert!(
            check_input_file(std::path::Path::new("/nonexistent/x"))
                .unwrap_err()
                .contains("cannot read")
        );
        assert!(
            check_input_file(
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("Cargo.toml")
                    .as_path()
            )
            .is_ok()
        );
    }
}
