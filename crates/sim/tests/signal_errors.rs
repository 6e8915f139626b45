//! Every `SignalError` variant, produced: CSV errors name the file, the line
//! (1-based) and the column (name and 1-based number); parameter errors name the
//! parameter by its path in the signal and say why.

use std::path::{Path, PathBuf};

use flexsense_sim::signal::{
    MultisineAmplitude, MultisinePhases, SampledSignal, Shaper, Signal, SignalError, Sine, Sweep,
};

/// A fresh directory for this test binary's files.
fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "flexsense-sim-signal-errors-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(name: &str, text: &str) -> PathBuf {
    let p = dir().join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn csv_reads_named_columns_and_interpolates() {
    let p = write(
        "good.csv",
        "# recorded on the bench\n\"time\", torque ,current\n0.0, 9, 0.0\n\n0.1, 9, 1.0\n0.3, 9, -1.0\n",
    );
    let s = SampledSignal::from_csv(&p, "time", "current").unwrap();
    assert_eq!(s.times(), &[0.0, 0.1, 0.3]);
    assert_eq!(s.values(), &[0.0, 1.0, -1.0]);
    let mut g = Signal::Samples(s).generator(0.05).unwrap();
    let x: Vec<f64> = (0..9).map(|_| g.next()).collect();
    let expected = [0.0, 0.5, 1.0, 0.5, 0.0, -0.5, -1.0, -1.0, -1.0];
    for (a, b) in x.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12, "{x:?}");
    }
}

/// A spreadsheet's byte-order mark, CRLF or lone-CR line ends, and semicolons or tabs
/// between the fields read as the plain file does; line numbers stay the file's.
#[test]
fn csv_reads_a_bom_cr_line_ends_and_other_separators() {
    let plain = "time,current\n0,0\n1,2\n2,4\n";
    let want = SampledSignal::from_csv(&write("plain.csv", plain), "time", "current").unwrap();
    let variants = [
        ("bom.csv", format!("\u{feff}{plain}")),
        ("crlf.csv", plain.replace('\n', "\r\n")),
        ("cr.csv", plain.replace('\n', "\r")),
        ("semi.csv", plain.replace(',', ";")),
        ("tab.csv", plain.replace(',', "\t")),
    ];
    for (name, text) in variants {
        let got = SampledSignal::from_csv(&write(name, &text), "time", "current")
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(got.times(), want.times(), "{name}");
        assert_eq!(got.values(), want.values(), "{name}");
    }
    // A mix of line ends; a tab-separated table with an unnamed index column first; a
    // quoted name holding a comma in a semicolon file.
    let mixed = "time,current\r\n0,0\r1,2\n2,4\r\n";
    let index = "\ttime\tcurrent\n0\t0\t0\n1\t1\t2\n2\t2\t4\n";
    let quoted = "\"time\";\"current, A\"\n0;0\n1;2\n2;4\n";
    for (name, text, column) in [
        ("mixed.csv", mixed, "current"),
        ("index.tsv", index, "current"),
        ("quoted.csv", quoted, "current, A"),
    ] {
        let got = SampledSignal::from_csv(&write(name, text), "time", column)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(got.times(), want.times(), "{name}");
        assert_eq!(got.values(), want.values(), "{name}");
    }
    let e = SampledSignal::from_csv(&write("cr_bad.csv", "t,v\r0,0\r1,x\r"), "t", "v")
        .unwrap_err()
        .to_string();
    assert!(e.contains("cr_bad.csv:3:"), "{e}");
}

#[test]
fn csv_bad_number_names_file_line_and_column() {
    let mut text = String::from("time,current\n");
    for k in 0..15 {
        text += &format!("{},{}\n", k as f64 * 0.01, k);
    }
    text += "0.15,abc\n"; // line 17
    let p = write("inputs.csv", &text);
    let e = SampledSignal::from_csv(&p, "time", "current").unwrap_err();
    assert!(
        matches!(
            &e,
            SignalError::CsvBadNumber {
                line: 17,
                number: 2,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        format!(
            "{}:17: column 2 `current`: `abc` is not a number (finite, at most 1e12 in magnitude)",
            p.display()
        )
    );
    assert!(
        e.to_string()
            .contains("inputs.csv:17: column 2 `current`: `abc` is not a number")
    );
    // Non-finite numbers are refused too, and so are those past 1e12.
    for (name, v) in [("nan.csv", "NaN"), ("big.csv", "1e300")] {
        let p = write(name, &format!("t,v\n0,1\n1,{v}\n"));
        assert!(
            SampledSignal::from_csv(&p, "t", "v")
                .unwrap_err()
                .to_string()
                .ends_with(&format!(
                    "{name}:3: column 2 `v`: `{v}` is not a number (finite, at most 1e12 in magnitude)"
                ))
        );
    }
}

#[test]
fn csv_empty_file_and_header_only() {
    let e = SampledSignal::from_csv(&write("empty.csv", ""), "t", "v").unwrap_err();
    assert!(matches!(
        e,
        SignalError::CsvEmpty {
            what: "no header line",
            ..
        }
    ));
    assert!(e.to_string().ends_with("empty.csv: no header line"), "{e}");
    let e =
        SampledSignal::from_csv(&write("header.csv", "t,v\n\n# nothing\n"), "t", "v").unwrap_err();
    assert!(e.to_string().ends_with("header.csv: no data rows"), "{e}");
}

#[test]
fn csv_missing_column_lists_the_header() {
    let p = write("cols.csv", "# comment first\ntime,torque\n0,1\n");
    let e = SampledSignal::from_csv(&p, "time", "current").unwrap_err();
    assert!(
        matches!(&e, SignalError::CsvMissingColumn { line: 2, .. }),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .ends_with("cols.csv:2: no column `current` in the header (columns: time, torque)"),
        "{e}"
    );
}

#[test]
fn csv_short_row_names_the_missing_field() {
    let p = write("short.csv", "a,b,time\n1,2,0.0\n1,2\n");
    let e = SampledSignal::from_csv(&p, "time", "a").unwrap_err();
    assert!(
        e.to_string()
            .ends_with("short.csv:3: column 3 `time`: missing (row has 2 fields)"),
        "{e}"
    );
}

#[test]
fn csv_non_monotonic_time_names_the_line() {
    let p = write("order.csv", "time,current\n0.0,1\n0.2,1\n0.1,1\n");
    let e = SampledSignal::from_csv(&p, "time", "current").unwrap_err();
    assert!(matches!(
        &e,
        SignalError::CsvNonMonotonicTime { line: 4, .. }
    ));
    assert!(
        e.to_string().ends_with(
            "order.csv:4: column 1 `time`: time 0.1 s is not after the previous time 0.2 s"
        ),
        "{e}"
    );
    let p = write("repeat.csv", "time,current\n0.0,1\n0.0,2\n");
    assert!(
        SampledSignal::from_csv(&p, "time", "current")
            .unwrap_err()
            .to_string()
            .contains("repeat.csv:3:")
    );
}

#[test]
fn csv_unreadable_file_names_the_file() {
    let p = Path::new("/nonexistent/flexsense/inputs.csv");
    let e = SampledSignal::from_csv(p, "t", "v").unwrap_err();
    assert!(matches!(e, SignalError::Io { .. }));
    assert!(
        e.to_string()
            .starts_with("/nonexistent/flexsense/inputs.csv: cannot read: "),
        "{e}"
    );
}

#[test]
fn sampled_signal_new_validates() {
    let e = SampledSignal::new(vec![0.0, 1.0], vec![1.0]).unwrap_err();
    assert_eq!(e.to_string(), "samples: 2 times but 1 values");
    assert_eq!(
        SampledSignal::new(vec![], vec![]).unwrap_err().to_string(),
        "samples: no samples (at least one is needed)"
    );
    let e = SampledSignal::new(vec![0.0, f64::NAN], vec![1.0, 2.0]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "samples: sample 1: time NaN is not finite, or past 1e12 in magnitude"
    );
    let e = SampledSignal::new(vec![0.0, 1.0], vec![1.0, f64::INFINITY]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "samples: sample 1: value inf is not finite, or past 1e12 in magnitude"
    );
    let e = SampledSignal::new(vec![0.0, 1.0], vec![1.0, -1e300]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "samples: sample 1: value -1e300 is not finite, or past 1e12 in magnitude"
    );
    let e = SampledSignal::new(vec![0.0, 2.0, 1.0], vec![1.0; 3]).unwrap_err();
    assert!(matches!(e, SignalError::NonMonotonicTime { index: 2, .. }));
    assert_eq!(
        e.to_string(),
        "samples: sample 2: time 1 s is not after the previous time 2 s"
    );
}

fn message(signal: Signal, dt: f64) -> String {
    let e = signal.generator(dt).expect_err("must be refused");
    assert!(matches!(e, SignalError::InvalidParameter { .. }), "{e:?}");
    e.to_string()
}

#[test]
fn invalid_parameters_are_named_by_their_path() {
    let dt = 1e-3; // Nyquist π/dt ≈ 3141.6 rad/s
    let sine = |w| Signal::Sine(Sine::new(1.0, w));
    let b = Box::new;
    let cases: Vec<(Signal, f64, &str)> = vec![
        (
            Signal::Constant(1.0),
            0.0,
            "sample_period = 0: must be finite and > 0 s",
        ),
        (
            Signal::Constant(f64::NAN),
            dt,
            "Constant.0 = NaN: must be finite",
        ),
        (
            Signal::Step {
                time: f64::INFINITY,
                before: 0.0,
                after: 1.0,
            },
            dt,
            "Step.time = inf: must be finite",
        ),
        (
            Signal::Pulse {
                start: 0.0,
                width: 0.0,
                amplitude: 1.0,
            },
            dt,
            "Pulse.width = 0: must be finite and > 0 s",
        ),
        (
            sine(4000.0),
            dt,
            "Sine.frequency = 4000: must be ≥ 0 rad/s and below the Nyquist frequency",
        ),
        (
            Signal::SumOfSines(vec![Sine::new(1.0, 1.0), Sine::new(f64::NAN, 1.0)]),
            dt,
            "SumOfSines[1].amplitude = NaN",
        ),
        (
            Signal::Multisine {
                amplitude: MultisineAmplitude::Rms(1.0),
                lines: vec![],
                phases: MultisinePhases::Schroeder,
            },
            dt,
            "Multisine.lines = []: needs at least one line",
        ),
        (
            Signal::Multisine {
                amplitude: MultisineAmplitude::PerLine(-1.0),
                lines: vec![1.0],
                phases: MultisinePhases::Schroeder,
            },
            dt,
            "Multisine.amplitude.PerLine = -1: must be finite and ≥ 0",
        ),
        (
            Signal::Multisine {
                amplitude: MultisineAmplitude::Rms(1.0),
                lines: vec![1.0, 0.0],
                phases: MultisinePhases::Schroeder,
            },
            dt,
            "Multisine.lines[1] = 0: must be > 0 rad/s",
        ),
        (
            Signal::Chirp {
                amplitude: 1.0,
                start_frequency: 0.0,
                end_frequency: 10.0,
                duration: 1.0,
                sweep: Sweep::Logarithmic,
            },
            dt,
            "Chirp.start_frequency = 0: must be > 0 rad/s",
        ),
        (
            Signal::Chirp {
                amplitude: 1.0,
                start_frequency: 1.0,
                end_frequency: 10.0,
                duration: -1.0,
                sweep: Sweep::Linear,
            },
            dt,
            "Chirp.duration = -1: must be finite and > 0 s",
        ),
        (
            Signal::BandLimitedNoise {
                std: -1.0,
                low: 1.0,
                high: 2.0,
                seed: 0,
            },
            dt,
            "BandLimitedNoise.std = -1",
        ),
        (
            Signal::BandLimitedNoise {
                std: 1.0,
                low: 5.0,
                high: 5.0,
                seed: 0,
            },
            dt,
            "BandLimitedNoise.high = 5: must be > low = 5 rad/s",
        ),
        (
            Signal::BandLimitedNoise {
                std: 1.0,
                low: 5.0,
                high: 4000.0,
                seed: 0,
            },
            dt,
            "BandLimitedNoise.high = 4000: must be > low",
        ),
        (
            Signal::BandLimitedNoise {
                std: 1.0,
                low: 1.001,
                high: 1.003,
                seed: 0,
            },
            dt,
            "BandLimitedNoise.high = 1.003: the band [1.001, 1.003] rad/s holds no line of the noise grid",
        ),
        (
            Signal::Shaped {
                signal: b(Signal::Constant(0.0)),
                shapers: vec![
                    Shaper::Zv {
                        frequency: 10.0,
                        damping_ratio: 0.0,
                    },
                    Shaper::Zvd {
                        frequency: 10.0,
                        damping_ratio: 1.0,
                    },
                ],
            },
            dt,
            "Shaped.shapers[1].Zvd.damping_ratio = 1: must be in [0, 1)",
        ),
        (
            Signal::Shaped {
                signal: b(Signal::Constant(0.0)),
                shapers: vec![Shaper::Zv {
                    frequency: -1.0,
                    damping_ratio: 0.0,
                }],
            },
            dt,
            "Shaped.shapers[0].Zv.frequency = -1: must be > 0 rad/s",
        ),
        (
            Signal::Shaped {
                signal: b(Signal::Constant(0.0)),
                shapers: vec![Shaper::Notch {
                    frequency: 50.0,
                    width: 0.0,
                }],
            },
            dt,
            "Shaped.shapers[0].Notch.width = 0: must be finite and > 0 rad/s",
        ),
        (
            Signal::Shaped {
                signal: b(sine(-1.0)),
                shapers: vec![],
            },
            dt,
            "Shaped.signal.Sine.frequency = -1",
        ),
        (
            Signal::Sum(vec![Signal::Constant(0.0), sine(1e9)]),
            dt,
            "Sum[1].Sine.frequency = 1000000000",
        ),
        (
            Signal::Scaled {
                gain: f64::NAN,
                signal: b(Signal::Constant(0.0)),
            },
            dt,
            "Scaled.gain = NaN: must be finite",
        ),
        (
            Signal::Delayed {
                delay: -0.1,
                signal: b(Signal::Constant(0.0)),
            },
            dt,
            "Delayed.delay = -0.1: must be finite and ≥ 0 s",
        ),
        (
            Signal::Window {
                start: 1.0,
                end: Some(1.0),
                signal: b(Signal::Constant(0.0)),
            },
            dt,
            "Window.end = 1: must be finite and > start = 1 s",
        ),
        (
            Signal::Scaled {
                gain: 1.0,
                signal: b(Signal::Delayed {
                    delay: 0.0,
                    signal: b(Signal::Sum(vec![Signal::Pulse {
                        start: f64::NAN,
                        width: 1.0,
                        amplitude: 1.0,
                    }])),
                }),
            },
            dt,
            "Scaled.signal.Delayed.signal.Sum[0].Pulse.start = NaN",
        ),
    ];
    for (signal, dt, expected) in cases {
        let m = message(signal, dt);
        assert!(m.starts_with(expected), "got `{m}`, expected `{expected}…`");
    }
}
