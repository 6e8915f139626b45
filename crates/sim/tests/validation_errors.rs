//! Every refused configuration gives a typed error that names the field and says why.

mod common;

use common::table1;
use flexsense_sim::signal::SampledSignal;
use flexsense_sim::{
    Chain, ContactStop, EngineChoice, ExternalTorque, Harmonic, Link, Signal, SimConfig, SimError,
    Simulator, Substeps,
};

fn base() -> SimConfig {
    table1(8.433e-4, 1e-4, Signal::Constant(0.1))
}

fn refuse(c: SimConfig) -> SimError {
    match Simulator::new(c) {
        Ok(_) => panic!("configuration accepted"),
        Err(e) => e,
    }
}

fn assert_message(e: &SimError, field: &str, parts: &[&str]) {
    let msg = e.to_string();
    assert_eq!(e.field(), field, "{msg}");
    assert!(msg.starts_with(field), "{msg}");
    for p in parts {
        assert!(msg.contains(p), "`{msg}` lacks `{p}`");
    }
}

#[test]
fn negative_mass_inertia() {
    let mut c = base();
    c.chain.inertias[2] = -1e-4;
    let e = refuse(c);
    assert!(matches!(e, SimError::NotPositive { .. }));
    assert_eq!(e.to_string(), "chain.inertias[2]: must be > 0, got -1e-4");
}

#[test]
fn zero_inertias() {
    let mut c = base();
    c.chain.inertias[0] = 0.0;
    assert_message(&refuse(c), "chain.inertias[0]", &["must be > 0", "got 0"]);
    let mut c = base();
    c.actuator.inertia = 0.0;
    assert_message(&refuse(c), "actuator.inertia", &["must be > 0"]);
    let mut c = base();
    c.nominal.inertia = -2e-5;
    assert_message(&refuse(c), "nominal.inertia", &["must be > 0"]);
}

#[test]
fn negative_stiffness_and_damping() {
    let mut c = base();
    c.chain.links[1].stiffness = -1.0;
    let e = refuse(c);
    assert!(matches!(e, SimError::Negative { .. }));
    assert_message(
        &e,
        "chain.links[1].stiffness",
        &["must be >= 0", "got -1e0"],
    );
    let mut c = base();
    c.chain.links[2].damping = -1e-3;
    assert_message(&refuse(c), "chain.links[2].damping", &["must be >= 0"]);
    let mut c = base();
    c.actuator.friction.viscous = -1e-6;
    assert_message(&refuse(c), "actuator.friction.viscous", &["must be >= 0"]);
}

#[test]
fn non_positive_or_non_finite_sample_period() {
    for dt in [0.0, -1e-4] {
        let mut c = base();
        c.timing.sample_period = dt;
        assert_message(&refuse(c), "timing.sample_period", &["must be > 0"]);
    }
    let mut c = base();
    c.timing.sample_period = f64::NAN;
    let e = refuse(c);
    assert!(matches!(e, SimError::NotFinite { .. }));
    assert_message(&e, "timing.sample_period", &["must be finite"]);
}

#[test]
fn fixed_substeps_too_coarse_for_the_fastest_mode() {
    let mut c = base();
    c.chain = Chain::paper_table1(8.433e-4);
    for l in &mut c.chain.links {
        l.stiffness = 1e4; // motor mode ~ 2.2e4 rad/s: |λ| dt = 2.2 at dt = 1e-4
    }
    c.engine = EngineChoice::Substepped;
    c.timing.substeps = Substeps::Fixed(1);
    let e = refuse(c.clone());
    let SimError::UnresolvedMode {
        frequency,
        step_needed,
        substeps_needed,
        ..
    } = e
    else {
        panic!("{e}")
    };
    let rate = flexsense_sim::modal_analysis(c.actuator.inertia, &c.chain).fastest_rate();
    assert!(
        (frequency / rate - 1.0).abs() < 1e-6,
        "{frequency} vs {rate}"
    );
    assert!((step_needed * frequency - 0.5).abs() < 1e-12);
    assert_eq!(substeps_needed, (rate * 1e-4 / 0.5).ceil() as u64);
    assert_message(
        &e,
        "timing.substeps",
        &["rad/s", "needs h <=", "substeps per sample"],
    );
    // The step it asks for is accepted.
    c.timing.substeps = Substeps::Fixed(substeps_needed as u32);
    assert!(Simulator::new(c.clone()).is_ok());
    // The exact engine is exact at any step: no error.
    c.engine = EngineChoice::Exact;
    c.timing.substeps = Substeps::Fixed(1);
    assert!(Simulator::new(c).is_ok());
}

#[test]
fn automatic_substeps_above_the_cap() {
    let mut c = base();
    c.chain.links[0].stiffness = 1e11; // 7e7 rad/s: under MAX_RATE, over the substep cap
    c.actuator.friction.coulomb = 1e-3; // nonlinear
    c.engine = EngineChoice::Substepped;
    let e = refuse(c.clone());
    assert!(matches!(e, SimError::TooManySubsteps { .. }), "{e}");
    assert_message(&e, "timing.substeps", &["rad/s", "cap of 10000"]);
    // The exponential engine integrates the stiff link exactly: only its nonlinear
    // terms bound its step.
    c.engine = EngineChoice::Exponential;
    assert!(Simulator::new(c.clone()).is_ok());
    // A stop stiff enough to need more than the cap is refused by it too.
    c.external.push(ExternalTorque::ContactStop(ContactStop {
        mass: None,
        angle: 0.1,
        side: flexsense_sim::StopSide::Positive,
        stiffness: 1e12,
        damping: 0.0,
    }));
    let e = refuse(c);
    assert!(matches!(e, SimError::TooManySubsteps { .. }), "{e}");
    assert_message(&e, "timing.substeps", &["rad/s", "cap of 10000"]);
}

#[test]
fn csv_source_with_a_bad_row_names_file_line_and_column() {
    let path = std::env::temp_dir().join(format!("flexsense-sim-bad-{}.csv", std::process::id()));
    std::fs::write(&path, "time,current\n0.0,0.1\n0.001,abc\n").unwrap();
    let result: Result<SampledSignal, SimError> =
        SampledSignal::from_csv(&path, "time", "current").map_err(SimError::from);
    std::fs::remove_file(&path).ok();
    let e = result.unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, SimError::Signal { .. }));
    for p in [
        path.display().to_string().as_str(),
        ":3:",
        "column 2",
        "`current`",
        "abc",
    ] {
        assert!(msg.contains(p), "`{msg}` lacks `{p}`");
    }
}

#[test]
fn bad_signal_is_named_by_its_field() {
    let mut c = base();
    c.input = Signal::Pulse {
        start: 0.0,
        width: -1.0,
        amplitude: 1.0,
    };
    assert_message(&refuse(c), "input", &["width"]);
    let mut c = base();
    c.external.push(ExternalTorque::Signal {
        mass: 1,
        signal: Signal::Constant(f64::NAN),
    });
    c.external.push(ExternalTorque::Signal {
        mass: 2,
        signal: Signal::Pulse {
            start: 0.0,
            width: 0.0,
            amplitude: 1.0,
        },
    });
    let e = refuse(c);
    assert!(e.field().starts_with("external["), "{e}");
}

#[test]
fn mass_indices_are_one_based_and_in_range() {
    for m in [0, 4] {
        let mut c = base();
        c.external.push(ExternalTorque::Signal {
            mass: m,
            signal: Signal::Constant(0.0),
        });
        let e = refuse(c);
        assert!(matches!(e, SimError::MassIndex { .. }));
        assert_message(&e, "external[0].mass", &["1..=3", &format!("got {m}")]);
    }
    let mut c = base();
    c.external.push(ExternalTorque::ContactStop(ContactStop {
        mass: Some(5),
        ..ContactStop::default()
    }));
    assert_message(&refuse(c), "external[0].mass", &["1..=3"]);
    let mut c = base();
    c.chain = Chain::default();
    c.external
        .push(ExternalTorque::ContactStop(ContactStop::default()));
    assert_message(&refuse(c), "external[0]", &["n = 0"]);
}

#[test]
fn other_refusals() {
    let mut c = base();
    c.chain.links.push(Link {
        stiffness: 1.0,
        damping: 0.0,
    });
    assert_message(&refuse(c), "chain.links", &["expected 3", "got 4"]);
    let mut c = base();
    c.initial.angles = vec![0.0; 2];
    assert_message(&refuse(c), "initial.angles", &["expected 3"]);
    let mut c = base();
    c.actuator.ripple = vec![Harmonic {
        order: 0,
        cos: 0.01,
        sin: 0.0,
    }];
    assert_message(&refuse(c), "actuator.ripple[0].order", &[">= 1"]);
    let mut c = base();
    c.actuator.friction.coulomb = 1e-3;
    c.actuator.friction.coulomb_velocity_scale = 0.0;
    assert_message(
        &refuse(c),
        "actuator.friction.coulomb_velocity_scale",
        &["must be > 0"],
    );
    let mut c = base();
    c.actuator.current_loop_bandwidth = Some(-1.0);
    assert_message(
        &refuse(c),
        "actuator.current_loop_bandwidth",
        &["must be > 0"],
    );
    let mut c = base();
    c.actuator.cogging = vec![Harmonic {
        order: 4,
        cos: 1e-3,
        sin: 0.0,
    }];
    c.engine = EngineChoice::Exact;
    assert_message(&refuse(c), "engine", &["linear plant"]);
    let mut c = base();
    c.timing.substeps = Substeps::Fixed(0);
    assert_message(&refuse(c), "timing.substeps", &["Fixed(0)"]);
    let mut c = base();
    c.external.push(ExternalTorque::ContactStop(ContactStop {
        stiffness: 0.0,
        ..ContactStop::default()
    }));
    assert_message(&refuse(c), "external[0].stiffness", &["must be > 0"]);
    let mut c = base();
    c.sensors.encoder_counts_per_rev = Some(0);
    let e = refuse(c);
    assert!(matches!(e, SimError::Sensor(_)));
    assert_message(&e, "sensors", &["encoder_counts_per_rev"]);
}

#[test]
fn a_plant_faster_than_max_rate_is_refused_before_any_eigenvalue_problem() {
    for (what, set) in [
        (
            "stiffness",
            Box::new(|c: &mut SimConfig| c.chain.links[0].stiffness = 1e306)
                as Box<dyn Fn(&mut SimConfig)>,
        ),
        (
            "inertia",
            Box::new(|c: &mut SimConfig| c.chain.inertias[0] = 1e-308),
        ),
        (
            "damping",
            Box::new(|c: &mut SimConfig| c.chain.links[1].damping = 1e306),
        ),
        (
            "current loop",
            Box::new(|c: &mut SimConfig| c.actuator.current_loop_bandwidth = Some(1e300)),
        ),
    ] {
        let mut c = base();
        set(&mut c);
        let e = refuse(c);
        assert!(e.to_string().contains("fastest rate"), "{what}: {e}");
    }
    // At the limit's scale but under it: accepted by this check (the substep cap may
    // still refuse it for a nonlinear plant).
    let mut c = base();
    c.chain.links[0].stiffness = 1e4;
    assert!(Simulator::new(c).is_ok());
}

#[test]
fn too_many_masses_and_substeps_are_refused() {
    let mut c = base();
    c.chain = flexsense_sim::Chain::uniform(vec![5e-4; flexsense_sim::MAX_MASSES + 1], 1.5, 1e-3);
    let e = refuse(c);
    assert_eq!(e.field(), "chain.inertias", "{e}");
    let mut c = base();
    c.timing.substeps = Substeps::Fixed(4_000_000_000);
    let e = refuse(c);
    assert_eq!(e.field(), "timing.substeps", "{e}");
}
