//! The truth boundary in the code, checked the way a reader would check it: the
//! estimation stages and the setup they read import neither the simulator nor a file
//! format (docs/DESIGN.md §1). Doc comments may link those modules; `use` lines and
//! paths in code may not.

use std::path::Path;

fn code_lines(file: &str) -> Vec<(usize, String)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .map(|(i, l)| (i + 1, l.to_owned()))
        .collect()
}

#[test]
fn estimation_and_setup_import_neither_the_simulator_nor_a_format() {
    const FORBIDDEN: &[&str] = &[
        "flexsense_sim",
        "toml",
        "serde",
        "crate::scenario",
        "crate::rig",
        "crate::logs",
        "crate::model_section",
        "crate::estimators_section",
        "crate::simulated",
        "crate::estimate",
        "crate::recording",
    ];
    let mut found = Vec::new();
    for file in ["src/estimation.rs", "src/online.rs", "src/setup.rs"] {
        for (n, line) in code_lines(file) {
            for f in FORBIDDEN {
                let at = line.find(f);
                // `crate::estimate` must not match `crate::estimation`.
                let whole = at.is_some_and(|i| {
                    !line[i + f.len()..].starts_with(|c: char| c.is_alphanumeric() || c == '_')
                });
                if whole {
                    found.push(format!("{file}:{n}: {line}"));
                }
            }
        }
    }
    assert!(found.is_empty(), "{found:#?}");
}

/// The estimator crate never depends on the simulator (nor the other way round).
#[test]
fn the_library_crates_do_not_depend_on_each_other_or_on_formats() {
    for (krate, other) in [
        ("crates/estimators/Cargo.toml", "flexsense-sim"),
        ("crates/sim/Cargo.toml", "flexsense-estimators"),
    ] {
        let text =
            std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(krate)).unwrap();
        let deps = text
            .split("[dependencies]")
            .nth(1)
            .unwrap_or("")
            .split("\n[")
            .next()
            .unwrap_or("");
        for dep in [other, "toml", "rerun", "clap", "serde"] {
            assert!(
                !deps.lines().any(|l| l.trim_start().starts_with(dep)),
                "{krate} depends on {dep}"
            );
        }
    }
}

/// Every `.rs` file under `dir` (recursively), as text.
fn rust_sources(dir: &Path, out: &mut String) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push_str(&std::fs::read_to_string(&p).unwrap_or_default());
        }
    }
}

#[test]
fn every_declared_dev_dependency_is_used() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut unused = Vec::new();
    for krate in [".", "crates/sim", "crates/estimators"] {
        let dir = root.join(krate);
        let manifest: toml::Table = std::fs::read_to_string(dir.join("Cargo.toml"))
            .unwrap()
            .parse()
            .unwrap();
        let Some(dev) = manifest.get("dev-dependencies").and_then(|d| d.as_table()) else {
            continue;
        };
        let mut code = String::new();
        for sub in ["src", "tests", "benches", "examples"] {
            rust_sources(&dir.join(sub), &mut code);
        }
        for name in dev.keys() {
            let ident = name.replace('-', "_");
            if !code.contains(&format!("{ident}::")) && !code.contains(&format!("use {ident}")) {
                unused.push(format!("{krate}: {name}"));
            }
        }
    }
    assert!(
        unused.is_empty(),
        "declared but unused dev-dependencies: {unused:?}"
    );
}
