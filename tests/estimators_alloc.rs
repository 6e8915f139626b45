//! The streaming pipeline (DOB → reflected torque → chain observers → external
//! torque) allocates nothing per sample: a counting global allocator sees zero
//! allocations over 10 000 steps after construction, for n = 3 and n = 10.
// A counting `GlobalAlloc` must implement an unsafe trait; it only forwards to
// the system allocator and bumps a per-thread counter.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use flexsense_estimators::actuator_identification::{ActuatorReport, Basis, Regressor};
use flexsense_estimators::disturbance_observer::ObserverConfig;
use flexsense_estimators::filters::Differentiator;
use flexsense_estimators::flexible_motion_observer::ChainParameters;
use flexsense_estimators::pipeline::{Pipeline, PipelineConfig};
use flexsense_estimators::sample::MeasuredSample;

struct Counting;

thread_local! {
    /// Allocations made by this thread: the test harness's other threads (timers,
    /// output capture) may allocate while the pipeline steps, and must not count.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: a thread being torn down has no thread-locals left; not ours to count.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn report(obs: ObserverConfig) -> ActuatorReport {
    let mut r = ActuatorReport::nominal(obs);
    r.basis = Basis::paper().with_coulomb(0.1).with_ripple(6, 4);
    r.coefficients = vec![0.0, 2e-5, 3e-6, 1e-4, 8e-4, -5e-4];
    r.standard_errors = vec![0.0; 6];
    r.fixed = vec![true, false, false, false, false, false];
    assert_eq!(r.basis.regressors[0], Regressor::TorqueConstantError);
    r
}

#[test]
fn pipeline_step_allocates_nothing() {
    for n in [3usize, 10] {
        let obs = ObserverConfig::paper(1e-4);
        let mut p = Pipeline::new(
            PipelineConfig {
                observer: obs,
                chain: ChainParameters::uniform(vec![5e-4; n], 1.5465, 8.433e-4),
                differentiator: Differentiator::Filtered { bandwidth: 600.0 },
            },
            &report(obs),
        )
        .unwrap();
        let samples: Vec<MeasuredSample> = (0..10_000)
            .map(|k| {
                let t = k as f64 * 1e-4;
                MeasuredSample {
                    current: (3.0 * t).sin(),
                    angle: t * t,
                    velocity: 2.0 * t,
                }
            })
            .collect();
        let before = allocations();
        let mut acc = 0.0;
        for s in &samples {
            acc += p.step(s).external_torque;
        }
        let after = allocations();
        assert!(acc.is_finite());
        println!("n = {n}: {} allocations in 10 000 steps", after - before);
        assert_eq!(after - before, 0, "n = {n}");
    }
}
