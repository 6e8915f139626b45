//! The rapier engine refuses what it cannot honour, naming the field (and, for a substep
//! too coarse for the stiffest link or the contact, the step it needs).

mod common;

use common::{table1, with_engine};
use flexsense_sim::{
    Chain, EngineChoice, RapierContact, RapierSettings, Signal, SimConfig, SimError, Simulator,
};

fn rapier(settings: RapierSettings) -> SimConfig {
    with_engine(
        table1(8.433e-4, 1e-4, Signal::Constant(0.1)),
        EngineChoice::Rapier(settings),
    )
}

fn refused(c: SimConfig) -> SimError {
    Simulator::new(c).expect_err("should be refused")
}

#[test]
fn substep_too_coarse_for_the_stiffest_link_names_the_step_needed() {
    // 1 ms samples, one rapier step: |λ|max h ≈ 0.28 is accepted; 100x stiffer links are not.
    let mut c = rapier(RapierSettings {
        substeps: 1,
        ..RapierSettings::default()
    });
    c.timing.sample_period = 1e-3;
    Simulator::new(c.clone()).unwrap();
    c.chain = Chain::uniform(c.chain.inertias.clone(), 154.65, 8.433e-4);
    match refused(c) {
        SimError::UnresolvedMode {
            field,
            step,
            step_needed,
            substeps_needed,
            ..
        } => {
            assert_eq!(field, "engine.rapier.substeps");
            assert_eq!(step, 1e-3);
            assert!(
                step_needed < 1e-3 / 5.0 && substeps_needed >= 6,
                "{step_needed} {substeps_needed}"
            );
        }
        e => panic!("{e}"),
    }
}

#[test]
fn contact_too_stiff_for_the_substep_is_refused() {
    let e = refused(rapier(RapierSettings {
        substeps: 1,
        contact: Some(RapierContact {
            natural_frequency: 2000.0,
            ..RapierContact::default()
        }),
        ..RapierSettings::default()
    }));
    assert_eq!(e.field(), "engine.rapier.substeps");
    assert!(e.to_string().contains("needs h <="), "{e}");
}

#[test]
fn bad_contact_fields_are_named() {
    let cases: [(RapierContact, &str); 4] = [
        (
            RapierContact {
                lever_length: 0.0,
                ..RapierContact::default()
            },
            "engine.rapier.contact.lever_length",
        ),
        (
            RapierContact {
                lever_width: 0.2,
                ..RapierContact::default()
            },
            "engine.rapier.contact.lever_width",
        ),
        (
            RapierContact {
                restitution: 1.5,
                ..RapierContact::default()
            },
            "engine.rapier.contact.restitution",
        ),
        (
            RapierContact {
                angle: 4.0,
                ..RapierContact::default()
            },
            "engine.rapier.contact.angle",
        ),
    ];
    for (contact, field) in cases {
        let e = refused(rapier(RapierSettings {
            contact: Some(contact),
            ..RapierSettings::default()
        }));
        assert_eq!(e.field(), field, "{e}");
    }
    let e = refused(rapier(RapierSettings {
        substeps: 0,
        ..RapierSettings::default()
    }));
    assert_eq!(e.field(), "engine.rapier.substeps");
    let mut c = rapier(RapierSettings {
        contact: Some(RapierContact::default()),
        ..RapierSettings::default()
    });
    c.chain = Chain::default();
    assert_eq!(refused(c).field(), "engine.rapier.contact");
}
