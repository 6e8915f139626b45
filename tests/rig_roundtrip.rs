//! Rig files are written by their serde types: for generated rigs, `parse(write(rig)) ==
//! rig`, bit for bit. The generator writes rig files field by field, over every section
//! and every alternative a rig file has (unloaded and loaded chains, each phase known,
//! prior or measured, each anchor, each differentiator, the Kalman tuning), with floats
//! drawn from continuous ranges so their shortest round-trip form is exercised.

use std::fmt::Write as _;
use std::path::Path;

use flexsense::rig;
use proptest::prelude::*;

/// Any float of `lo..hi`, written as TOML (Rust's `Debug` is the shortest round-trip form).
fn float(lo: f64, hi: f64) -> impl Strategy<Value = String> {
    (lo..hi).prop_map(|v| format!("{v:?}"))
}

/// A list of `n` floats of `lo..hi`.
fn floats(n: usize, lo: f64, hi: f64) -> impl Strategy<Value = String> {
    prop::collection::vec(lo..hi, n).prop_map(|v| {
        let cells: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
        format!("[{}]", cells.join(", "))
    })
}

/// `Some(line)` or nothing: an optional field.
fn maybe(line: impl Strategy<Value = String>) -> impl Strategy<Value = String> {
    prop::option::of(line).prop_map(|l| l.map_or_else(String::new, |l| format!("{l}\n")))
}

/// `[model]` for `n` masses, and whether the model has a prior and encoder counts.
fn model(n: usize) -> impl Strategy<Value = (String, bool, bool)> {
    let basis = prop::sample::subsequence(
        vec![
            "velocity",
            "acceleration",
            "coulomb",
            "ripple:6",
            "ripple:12",
            "cogging:4",
        ],
        // At least one term besides the anchor's `current`: phase 1 must fit something.
        1..=6,
    );
    let actuator = (
        float(1e-6, 1e-3),
        float(0.01, 1.0),
        maybe((1u32..12).prop_map(|p| format!("pole_pairs = {p}"))),
        prop::option::of(basis),
        maybe(float(1e-3, 1.0).prop_map(|v| format!("coulomb_velocity_scale_rad_per_s = {v}"))),
    )
        .prop_map(|(j, k, pp, basis, scale)| {
            let mut s = format!(
                "[model.actuator]\ninertia_kgm2 = {j}\ntorque_constant_nm_per_a = {k}\n{pp}"
            );
            if let Some(b) = basis {
                let mut terms = vec!["\"current\"".to_owned()];
                terms.extend(b.iter().map(|t| format!("{t:?}")));
                let _ = writeln!(s, "basis = [{}]", terms.join(", "));
            }
            s + &scale
        });
    let ratios = prop_oneof![
        Just(String::new()),
        Just("stiffness_ratios = \"uniform\"\n".to_owned()),
        prop::collection::vec(0.3f64..3.0, n.saturating_sub(1)).prop_map(|r| {
            let mut cells = vec!["1.0".to_owned()];
            cells.extend(r.iter().map(|x| format!("{x:?}")));
            format!("stiffness_ratios = [{}]\n", cells.join(", "))
        }),
    ];
    let prior = prop_oneof![
        Just(None),
        (float(0.1, 100.0), float(0.0, 0.1)).prop_map(|(k, b)| Some(format!(
            "stiffness_nm_per_rad = {k}\ndamping_nms_per_rad = {b}\n"
        ))),
        (floats(n, 0.1, 100.0), floats(n, 0.0, 0.1)).prop_map(|(k, b)| Some(format!(
            "stiffness_nm_per_rad = {k}\ndamping_nms_per_rad = {b}\n"
        ))),
    ];
    let sensors = (
        maybe(
            prop::sample::select(vec!["ideal", "lab", "coarse"])
                .prop_map(|p| format!("preset = {p:?}")),
        ),
        prop::option::of(1000u64..100_000),
        maybe(float(0.0, 0.05).prop_map(|v| format!("current_noise_std_a = {v}"))),
        maybe(
            prop::sample::select(vec!["backward_difference", "instantaneous"])
                .prop_map(|v| format!("velocity = {v:?}")),
        ),
        maybe(
            prop::sample::select(vec!["zero_order_hold", "sampled"])
                .prop_map(|v| format!("current = {v:?}")),
        ),
    );
    (actuator, floats(n, 1e-5, 1e-2), ratios, prior, sensors).prop_map(
        move |(actuator, inertias, ratios, prior, (preset, counts, noise, velocity, current))| {
            let mut s = actuator;
            let _ = write!(s, "\n[model.chain]\ninertias_kgm2 = {inertias}\n");
            if n > 0 {
                s += &ratios;
                if let Some(p) = &prior {
                    s += p;
                }
            }
            s += "\n[model.sensors]\n";
            s += &preset;
            if let Some(c) = counts {
                let _ = writeln!(s, "encoder_counts_per_rev = {c}");
            }
            s += &noise;
            s += &velocity;
            s += &current;
            (s, n > 0 && prior.is_some(), counts.is_some())
        },
    )
}

/// `[identification.actuator]`, or nothing.
fn actuator_phase() -> impl Strategy<Value = String> {
    let terms = prop::sample::subsequence(
        vec![
            "inertia_mismatch",
            "viscous_friction",
            "coulomb_friction",
            "ripple6_cos",
            "ripple6_sin",
            "offset",
        ],
        1..=6,
    );
    prop_oneof![
        Just(String::new()),
        Just("[identification.actuator]\nknown = \"nominal\"\n".to_owned()),
        (terms, prop::collection::vec(-1e-2f64..1e-2, 6)).prop_map(|(t, v)| {
            let cells: Vec<String> = t
                .iter()
                .zip(&v)
                // A negative mismatch could take the rotor below zero, which the rig
                // refuses: a heavier rotor is always one.
                .map(|(t, v)| {
                    let v = if *t == "inertia_mismatch" {
                        v.abs()
                    } else {
                        *v
                    };
                    format!("{{ term = {t:?}, value = {v:?} }}")
                })
                .collect();
            format!(
                "[identification.actuator]\nknown = \"values\"\nvalues = [{}]\n",
                cells.join(", ")
            )
        }),
        (
            maybe(float(0.0, 2.0).prop_map(|v| format!("settle_s = {v}"))),
            prop_oneof![
                Just(String::new()),
                Just("anchor = \"nominal\"\n".to_owned()),
                float(0.01, 1.0)
                    .prop_map(|k| format!("anchor = {{ torque_constant_nm_per_a = {k} }}\n")),
                float(1e-6, 1e-2).prop_map(|j| format!("anchor = {{ inertia_kgm2 = {j} }}\n")),
            ],
        )
            .prop_map(|(settle, anchor)| format!("[identification.actuator]\n{settle}{anchor}")),
    ]
}

/// `[identification.chain]` for `n` links, or nothing (`prior`: the model has one).
fn chain_phase(n: usize, prior: bool, dt: f64) -> BoxedStrategy<String> {
    if n == 0 {
        return Just(String::new()).boxed();
    }
    let nyquist = std::f64::consts::PI / dt;
    let mut options = vec![
        Just(String::new()).boxed(),
        (floats(n, 0.1, 100.0), floats(n, 0.0, 0.1))
            .prop_map(|(k, b)| {
                format!("[identification.chain]\nknown = {{ stiffness_nm_per_rad = {k}, damping_nms_per_rad = {b} }}\n")
            })
            .boxed(),
        (
            maybe(float(0.0, 3.0).prop_map(|v| format!("settle_s = {v}"))),
            maybe(prop::sample::select(vec!["paper", "corrected"]).prop_map(|m| format!("use_mode = {m:?}"))),
            prop_oneof![
                Just(String::new()),
                Just("fit = \"time_domain\"\n".to_owned()),
                prop::collection::vec(0.5f64..(nyquist.min(200.0)), 2..5).prop_map(|l| {
                    let cells: Vec<String> = l.iter().map(|x| format!("{x:?}")).collect();
                    format!("fit = \"phasor\"\nlines_rad_per_s = [{}]\n", cells.join(", "))
                }),
            ],
        )
            .prop_map(|(settle, mode, fit)| format!("[identification.chain]\n{settle}{mode}{fit}"))
            .boxed(),
    ];
    if prior {
        options.push(Just("[identification.chain]\nknown = \"prior\"\n".to_owned()).boxed());
    }
    prop::strategy::Union::new(options).boxed()
}

/// `[estimators]` for `n` masses.
fn estimators(n: usize) -> impl Strategy<Value = String> {
    let methods =
        prop::sample::subsequence(vec!["paper", "rigid", "rigid_motion", "kalman"], 1..=4);
    let differentiator = prop_oneof![
        Just(String::new()),
        float(10.0, 500.0).prop_map(|b| format!("\n[estimators.differentiator]\nkind = \"filtered\"\nbandwidth_rad_per_s = {b}\n")),
        (2usize..30, 2usize..5).prop_map(|(h, o)| {
            let window = 2 * h + 1;
            format!("\n[estimators.differentiator]\nkind = \"savitzky_golay\"\nwindow = {window}\norder = {}\n", o.min(window - 1))
        }),
    ];
    let kalman = (
        prop_oneof![
            Just(String::new()),
            prop::sample::select(vec!["random_walk", "constant_rate", "harmonic_detect"])
                .prop_map(|m| format!("torque_model = {m:?}\n")),
            float(0.5, 100.0)
                .prop_map(|w| format!("torque_model = {{ harmonic_rad_per_s = {w} }}\n")),
            prop::collection::vec(float(0.0, 100.0), 1..=4).prop_map(|w| format!(
                "torque_model = {{ harmonics_rad_per_s = [{}] }}\n",
                w.iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        ],
        maybe(float(0.01, 10.0).prop_map(|v| format!("torque_rate_nm_per_s = {v}"))),
        maybe(float(0.01, 100.0).prop_map(|v| format!("torque_acceleration_nm_per_s2 = {v}"))),
        maybe(float(1e-7, 1e-3).prop_map(|v| format!("model_torque_std_nm = {v}"))),
        maybe(float(1e-4, 0.05).prop_map(|v| format!("current_noise_std_a = {v}"))),
        maybe(
            prop::sample::select(vec!["steady_state", "time_varying"])
                .prop_map(|g| format!("gain = {g:?}")),
        ),
        maybe((1..=n.max(1)).prop_map(|m| format!("external_mass = {m}"))),
    )
        .prop_map(move |(model, rate, acc, std, noise, gain, mass)| {
            let mass = if n == 0 { String::new() } else { mass };
            format!("\n[estimators.kalman]\n{model}{rate}{acc}{std}{noise}{gain}{mass}")
        });
    (
        maybe(float(10.0, 1000.0).prop_map(|v| format!("bandwidth_rad_per_s = {v}"))),
        prop::option::of(methods),
        differentiator,
        prop::option::of(kalman),
    )
        .prop_map(move |(bandwidth, methods, differentiator, kalman)| {
            let mut s = format!("[estimators]\n{bandwidth}");
            let mut with_kalman = false;
            if let Some(m) = methods {
                // An unloaded actuator has no chain: only the rigid methods apply.
                let m: Vec<&str> = m.into_iter().filter(|m| n > 0 || *m == "rigid").collect();
                if !m.is_empty() {
                    with_kalman = m.contains(&"kalman");
                    let cells: Vec<String> = m.iter().map(|m| format!("{m:?}")).collect();
                    let _ = writeln!(s, "methods = [{}]", cells.join(", "));
                }
            }
            s += &differentiator;
            if let (true, Some(k)) = (with_kalman, kalman) {
                s += &k;
            }
            s
        })
}

/// A whole rig file.
fn rig_file() -> impl Strategy<Value = String> {
    (0usize..=5, 1e-4f64..1e-3).prop_flat_map(|(n, dt)| {
        model(n).prop_flat_map(move |(model, prior, counts)| {
            (
                Just(model),
                maybe(float(1e-6, 0.1).prop_map(|v| format!("sample_tolerance = {v}"))),
                if counts {
                    prop::sample::select(vec!["rad", "deg", "rev", "counts"]).boxed()
                } else {
                    prop::sample::select(vec!["rad", "deg", "rev"]).boxed()
                },
                prop::sample::select(vec!["", "input = \"current\"\n", "input = \"torque\"\n"]),
                actuator_phase(),
                chain_phase(n, prior, dt),
                maybe(float(0.0, 3.0).prop_map(|v| format!("settle_s = {v}"))),
                estimators(n),
            )
                .prop_map(move |(model, tolerance, position, input, actuator, chain, settle, estimators)| {
                    format!(
                        "[rig]\nname = \"generated\"\ndescription = \"a \\\"quoted\\\" rig, with\\ttabs\"\n\n{model}\n[log]\nsample_period_s = {dt:?}\n{tolerance}{input}position = {position:?}\n\n{actuator}\n{chain}\n[run]\n{settle}\n{estimators}"
                    )
                })
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn a_written_rig_reads_back_as_the_same_rig(text in rig_file()) {
        let path = Path::new("generated.toml");
        let rig = match rig::parse(path, &text) {
            Ok(r) => r,
            Err(e) => return Err(TestCaseError::fail(format!("the generator wrote an invalid rig: {e}\n{text}"))),
        };
        let written = rig.to_toml().unwrap();
        let again = rig::parse(path, &written)
            .map_err(|e| TestCaseError::fail(format!("the written rig does not parse: {e}\n{written}")))?;
        prop_assert_eq!(&again, &rig, "written:\n{}", written);
        // Writing is deterministic: the second write is the first.
        prop_assert_eq!(again.to_toml().unwrap(), written);
    }
}
