//! Sensors where they are: the primary encoder on any body, extra encoders and link torque
//! transducers.
//!
//! Pins: an unquantized extra encoder on the tip reads the truth angle bit for bit under
//! every engine, a quantized one floors it; a noiseless link transducer reads
//! `Truth::link_torques` bit for bit, a noisy one has the configured standard deviation;
//! the primary encoder on mass `n` reads that mass; adding an extra sensor leaves the drive's
//! current noise bit-identical; bad indices are refused naming the field.

mod common;

use std::f64::consts::TAU;

use common::{paper_nonlinear, table1, with_engine};
use flexsense_sim::signal::Sine;
use flexsense_sim::{
    EngineChoice, ExtraSensor, Record, Sensors, Signal, SimConfig, SimError, Simulator,
    VelocityMeasurement,
};

fn base() -> SimConfig {
    let mut c = table1(8.433e-4, 1e-4, Signal::Sine(Sine::new(0.3, 20.0)));
    c.initial.angles = vec![0.01, -0.02, 0.05];
    c
}

fn engines() -> Vec<EngineChoice> {
    let mut e = vec![
        EngineChoice::Exact,
        EngineChoice::Substepped,
        EngineChoice::Exponential,
    ];
    if cfg!(feature = "rapier") {
        e.push(EngineChoice::Rapier(Default::default()));
    }
    e
}

fn run(c: SimConfig, samples: usize) -> Record {
    Simulator::new(c).unwrap().run(samples)
}

#[test]
fn unquantized_extra_encoder_on_the_tip_reads_the_truth_angle_under_every_engine() {
    for engine in engines() {
        let mut c = with_engine(base(), engine);
        c.extra_sensors = vec![
            ExtraSensor::Encoder {
                dof: 3,
                counts_per_rev: None,
            },
            ExtraSensor::Encoder {
                dof: 0,
                counts_per_rev: None,
            },
        ];
        let r = run(c, 2000);
        assert_eq!(r.measured.extra.len(), 2);
        assert_eq!(r.measured.extra[0], r.truth.angles[2], "{engine:?}");
        assert_eq!(r.measured.extra[1], r.truth.motor_angle, "{engine:?}");
        assert!(r.truth.angles[2].iter().any(|&x| x != 0.0));
    }
}

#[test]
fn quantized_extra_encoder_floors_the_angle() {
    let counts = 1000u64;
    let q = TAU / counts as f64;
    let mut c = base();
    c.extra_sensors = vec![ExtraSensor::Encoder {
        dof: 2,
        counts_per_rev: Some(counts),
    }];
    let r = run(c, 3000);
    let mut distinct = 0;
    for (k, (&reading, &truth)) in r.measured.extra[0]
        .iter()
        .zip(&r.truth.angles[1])
        .enumerate()
    {
        assert_eq!(reading, (truth / q).floor() * q, "sample {k}");
        let e = truth - reading;
        assert!((0.0..q * (1.0 + 1e-12)).contains(&e), "sample {k}: {e:e}");
        if e > 1e-3 * q {
            distinct += 1;
        }
    }
    // The quantization is visible (not the truth passed through).
    assert!(distinct > 2500, "{distinct}");
}

#[test]
fn noiseless_link_transducer_reads_the_truth_link_torque() {
    for engine in engines() {
        let mut c = with_engine(base(), engine);
        c.extra_sensors = (1..=3)
            .map(|link| ExtraSensor::LinkTorque {
                link,
                noise_std: 0.0,
            })
            .collect();
        let r = run(c, 2000);
        for l in 0..3 {
            assert_eq!(r.measured.extra[l], r.truth.link_torques[l], "{engine:?}");
        }
    }
}

#[test]
fn noisy_link_transducer_has_the_stated_standard_deviation() {
    let std = 2e-3;
    let mut c = paper_nonlinear(Signal::Sine(Sine::new(0.3, 5.0)));
    c.sensors.seed = 11;
    c.extra_sensors = vec![
        ExtraSensor::LinkTorque {
            link: 2,
            noise_std: std,
        },
        ExtraSensor::LinkTorque {
            link: 2,
            noise_std: std,
        },
    ];
    let n = 20_000;
    let r = run(c, n);
    let err: Vec<f64> = r.measured.extra[0]
        .iter()
        .zip(&r.truth.link_torques[1])
        .map(|(m, t)| m - t)
        .collect();
    let mean = err.iter().sum::<f64>() / n as f64;
    let sd = (err.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    assert!((sd / std - 1.0).abs() < 0.1, "std {sd:e} for {std:e}");
    assert!(mean.abs() < 5.0 * std / (n as f64).sqrt(), "mean {mean:e}");
    // Two sensors, two streams.
    let same = (0..n)
        .filter(|&k| r.measured.extra[0][k] == r.measured.extra[1][k])
        .count();
    assert!(same < 10, "{same} identical readings");
}

#[test]
fn encoder_on_the_last_mass_reads_that_mass() {
    let mut c = base();
    c.sensors.encoder_dof = 3;
    c.sensors.velocity = VelocityMeasurement::Ideal;
    let r = run(c.clone(), 2000);
    assert_eq!(r.measured.angle, r.truth.angles[2]);
    assert_eq!(r.measured.velocity, r.truth.velocities[2]);
    assert_ne!(r.measured.angle, r.truth.motor_angle);

    // Quantized, backward difference: the same rules, on mass 3.
    c.sensors.velocity = VelocityMeasurement::BackwardDifference;
    c.sensors.encoder_counts_per_rev = Some(4096);
    let q = TAU / 4096.0;
    let r = run(c, 2000);
    for k in 0..r.len() {
        let theta = r.truth.angles[2][k];
        assert_eq!(r.measured.angle[k], (theta / q).floor() * q);
        let v = if k == 0 {
            0.0
        } else {
            (r.measured.angle[k] - r.measured.angle[k - 1]) / 1e-4
        };
        assert_eq!(r.measured.velocity[k], v);
    }
}

#[test]
fn adding_extra_sensors_leaves_the_drive_noise_bit_identical() {
    let mut c = base();
    c.sensors = Sensors {
        encoder_counts_per_rev: Some(65_536),
        current_noise_std: 5e-3,
        current_adc_bits: Some(12),
        current_adc_range: 5.0,
        seed: 3,
        ..Sensors::default()
    };
    let plain = run(c.clone(), 3000);
    c.extra_sensors = vec![
        ExtraSensor::LinkTorque {
            link: 1,
            noise_std: 1e-2,
        },
        ExtraSensor::Encoder {
            dof: 1,
            counts_per_rev: Some(100),
        },
    ];
    let with = run(c.clone(), 3000);
    assert_eq!(plain.measured.current, with.measured.current);
    assert_eq!(plain.measured.angle, with.measured.angle);
    assert_eq!(plain.measured.velocity, with.measured.velocity);
    assert_eq!(plain.truth, with.truth);
    // Appending a sensor leaves the earlier ones' noise unchanged; reset reruns them.
    c.extra_sensors.push(ExtraSensor::LinkTorque {
        link: 3,
        noise_std: 1e-2,
    });
    let mut sim = Simulator::new(c).unwrap();
    let more = sim.run(3000);
    assert_eq!(more.measured.extra[0], with.measured.extra[0]);
    assert_eq!(more.measured.extra[1], with.measured.extra[1]);
    sim.reset();
    assert_eq!(sim.run(3000), more);
}

#[test]
fn step_and_record_carry_one_reading_per_extra_sensor() {
    let mut c = base();
    c.extra_sensors = vec![ExtraSensor::LinkTorque {
        link: 1,
        noise_std: 0.0,
    }];
    let mut sim = Simulator::new(c).unwrap();
    let s = sim.step().clone();
    assert_eq!(s.extra, vec![s.truth.link_torques[0]]);
    // A record built by hand takes the sample's extra sensors.
    let mut r = Record::with_capacity(3, 2, 1e-4);
    r.push(&s);
    r.push(sim.step());
    assert_eq!(r.measured.extra.len(), 1);
    assert_eq!(r.measured.extra[0].len(), 2);
    // Without extra sensors, nothing.
    let r = run(base(), 10);
    assert!(r.measured.extra.is_empty());
}

fn refuse(c: SimConfig) -> SimError {
    match Simulator::new(c) {
        Ok(_) => panic!("configuration accepted"),
        Err(e) => e,
    }
}

fn assert_refused(c: SimConfig, field: &str, part: &str) {
    let e = refuse(c);
    let msg = e.to_string();
    assert_eq!(e.field(), field, "{msg}");
    assert!(msg.starts_with(field), "{msg}");
    assert!(msg.contains(part), "`{msg}` lacks `{part}`");
}

#[test]
fn bad_sensor_indices_and_values_are_refused_naming_the_field() {
    let mut c = base();
    c.sensors.encoder_dof = 4;
    assert_refused(c, "sensors.encoder_dof", "0..=3");

    let with = |s: Vec<ExtraSensor>| {
        let mut c = base();
        c.extra_sensors = s;
        c
    };
    let ok = ExtraSensor::Encoder {
        dof: 3,
        counts_per_rev: None,
    };
    assert!(Simulator::new(with(vec![ok])).is_ok());
    assert_refused(
        with(vec![
            ok,
            ExtraSensor::Encoder {
                dof: 4,
                counts_per_rev: None,
            },
        ]),
        "extra_sensors[1].dof",
        "got 4",
    );
    assert_refused(
        with(vec![ExtraSensor::Encoder {
            dof: 1,
            counts_per_rev: Some(0),
        }]),
        "extra_sensors[0].counts_per_rev",
        ">= 1",
    );
    for link in [0, 4] {
        assert_refused(
            with(vec![ExtraSensor::LinkTorque {
                link,
                noise_std: 0.0,
            }]),
            "extra_sensors[0].link",
            "1..=3",
        );
    }
    assert_refused(
        with(vec![ExtraSensor::LinkTorque {
            link: 1,
            noise_std: -1.0,
        }]),
        "extra_sensors[0].noise_std",
        ">= 0",
    );
    assert_refused(
        with(vec![ExtraSensor::LinkTorque {
            link: 1,
            noise_std: f64::NAN,
        }]),
        "extra_sensors[0].noise_std",
        "finite",
    );
    // The unloaded actuator has no link.
    let mut c = SimConfig::new(Default::default(), Signal::Constant(0.1));
    c.extra_sensors = vec![ExtraSensor::LinkTorque {
        link: 1,
        noise_std: 0.0,
    }];
    assert_refused(c, "extra_sensors[0].link", "n = 0");
}

/// A record emptied by `clear` and filled again equals a new record of the same samples
/// (every series, the extra sensors' included), whatever it held before.
#[test]
fn a_cleared_record_refills_as_a_new_one() {
    let mut c = base();
    c.extra_sensors = vec![ExtraSensor::Encoder {
        dof: 2,
        counts_per_rev: Some(4096),
    }];
    let mut sim = Simulator::new(c).unwrap();
    let n = sim.config().chain.len();
    let mut reused = Record::with_capacity(n, 4, 1e-4);
    for _ in 0..7 {
        reused.push(sim.step());
    }
    reused.clear();
    assert!(reused.is_empty() && reused.masses() == n);
    let mut fresh = Record::with_capacity(n, 0, 1e-4);
    for _ in 0..3 {
        let s = sim.step().clone();
        reused.push(&s);
        fresh.push(&s);
    }
    assert_eq!(reused, fresh);
    assert_eq!(reused.measured.extra.len(), 1);
    assert_eq!(reused.truth.actuator.ripple.len(), 3);
}
