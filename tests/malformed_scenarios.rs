//! Malformed scenario files (`tests/malformed/*.toml`) each give the located
//! error they announce, never a panic. Each file starts with `# expect: TEXT`
//! lines: every TEXT must appear in the error message (file, line and column,
//! field path, reason, "did you mean" hint). The binary file has no header and
//! is listed here.

use std::path::Path;

use flexsense::scenario::{self, convert};

/// Parse and convert; the error as the CLI would print it.
fn error_of(path: &Path) -> Option<String> {
    let result = std::panic::catch_unwind(|| match scenario::load(path) {
        Err(e) => Some(e.to_string()),
        Ok(s) => convert::plan(&s, None).err().map(|e| e.to_string()),
    });
    result.unwrap_or_else(|_| panic!("{}: panicked instead of reporting an error", path.display()))
}

fn expectations(path: &Path) -> Vec<String> {
    if path.file_name().is_some_and(|n| n == "binary_garbage.toml") {
        return vec![
            "binary_garbage.toml:1:".into(),
            "not UTF-8".into(),
            "binary".into(),
        ];
    }
    std::fs::read_to_string(path)
        .expect("readable")
        .lines()
        .filter_map(|l| l.strip_prefix("# expect: ").map(str::to_owned))
        .collect()
}

#[test]
fn every_malformed_scenario_gives_its_located_error() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/malformed");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("tests/malformed exists")
        .filter_map(|e| Some(e.ok()?.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 20,
        "only {} malformed scenarios",
        files.len()
    );
    let mut failures = Vec::new();
    for path in &files {
        let expect = expectations(path);
        assert!(
            !expect.is_empty(),
            "{}: no `# expect:` lines",
            path.display()
        );
        match error_of(path) {
            None => failures.push(format!("{}: accepted, expected an error", path.display())),
            Some(msg) => {
                for e in &expect {
                    if !msg.contains(e.as_str()) {
                        failures.push(format!(
                            "{}: message lacks {e:?}:\n    {msg}",
                            path.display()
                        ));
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A misspelled key is one mistake: the field it meant is not reported missing beside it
/// (`[plant.chian]` had first said `plant.actuator: missing field chain`).
#[test]
fn a_misspelled_key_is_not_also_reported_missing() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/malformed");
    let msg = error_of(&dir.join("plant_subsection_misspelled.toml")).expect("refused");
    assert!(!msg.contains("missing field"), "{msg}");
    // `ScenarioErrors` displays one error per line.
    assert_eq!(msg.lines().count(), 1, "one problem: {msg}");
}

/// A misspelled key is one error, wherever its table's header sits: the consequence
/// (the key it meant, missing) is found in the text as blanked, not in the original
/// (a subtable header left after the blanked one, no comment line before the first
/// header, the first element of an array of tables); a top-level missing field names
/// no table.
#[test]
fn a_misspelled_key_is_one_error_wherever_its_table_starts() {
    let tail = "\n[run]\nduration_s = 1.0\nsettle_s = 0.1\n\
                input = { kind = \"sine\", amplitude = 0.1, frequency_rad_per_s = 2.0 }\n\n\
                [model.actuator]\ninertia_kgm2 = 2.09e-5\ntorque_constant_nm_per_a = 0.0406\n\n\
                [model.chain]\ninertias_kgm2 = [5e-4]\nstiffness_nm_per_rad = 1.5\n\
                damping_nms_per_rad = 1e-3\n";
    let chain = "inertias_kgm2 = [5e-4]\nstiffness_nm_per_rad = 1.5\ndamping_nms_per_rad = 1e-3\n";
    let cases = [
        (
            format!(
                "[scenario]\nname = \"m\"\n\n[plant.chian]\n{chain}\n[plant.sensors]\npreset = \"lab\"\n{tail}"
            ),
            "plant.chian",
        ),
        (
            format!("[scenario]\nname = \"m\"\n\n[plant.chian]\n{chain}{tail}"),
            "plant.chian",
        ),
        (
            format!(
                "[scenario]\nname = \"m\"\n\n[plant.chain]\n{chain}{tail}\n\
                 [[run.external_torques]]\nmas = 1\nsignal = {{ kind = \"constant\", value = 0.1 }}\n"
            ),
            "run.external_torques[0].mas",
        ),
    ];
    for (text, field) in cases {
        let errors = scenario::parse(Path::new("m.toml"), text.clone().into_bytes())
            .err()
            .unwrap_or_else(|| panic!("accepted:\n{text}"));
        let fields: Vec<Option<&str>> = errors.0.iter().map(|e| e.field.as_deref()).collect();
        assert_eq!(fields, [Some(field)], "{errors}\n--\n{text}");
    }
    // A top-level section missing: no table named before it.
    let text = format!("[scenario]\nname = \"m\"\n{tail}");
    let errors = scenario::parse(Path::new("m.toml"), text.into_bytes()).unwrap_err();
    assert_eq!(errors.0.len(), 1, "{errors}");
    assert_eq!(errors.0[0].field, None, "{errors}");
    assert!(
        errors.to_string().contains("missing field `plant`"),
        "{errors}"
    );
}
