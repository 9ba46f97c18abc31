//! A 10 s helix episode (5000 steps) with each controller (issue target: ≤ 1.5 ms for ASTSMC), and
//! the controller update alone.

use std::hint::black_box;

use controller::{AnyController, ControlInput, Controller, ControllerKind, Gains, Trajectory};
use criterion::{Criterion, criterion_group, criterion_main};
use plant::Plant;
use scenario::Scenario;

fn episode(c: &mut Criterion) {
    let scenario = Scenario::builtin("nominal").expect("built-in");
    for kind in ControllerKind::ALL {
        let gains = Gains::load(kind, None).expect("built-in gains");
        c.bench_function(&format!("episode_10s_{kind}"), |b| {
            b.iter(|| runner::fly(black_box(&scenario), black_box(&gains), &mut ()))
        });
    }
}

fn controller_update(c: &mut Criterion) {
    let scenario = Scenario::builtin("nominal").expect("built-in");
    let state = *Plant::for_scenario(&scenario).state();
    let reference = Trajectory::new(scenario.reference).sample(1.0);
    for kind in ControllerKind::ALL {
        let mut controller =
            AnyController::new(&Gains::load(kind, None).expect("gains"), &scenario.vehicle);
        c.bench_function(&format!("controller_update_{kind}"), |b| {
            b.iter(|| {
                controller.update(black_box(&ControlInput {
                    t_s: 1.0,
                    dt_s: 0.002,
                    state: &state,
                    reference: &reference,
                }))
            })
        });
    }
}

criterion_group!(benches, episode, controller_update);
criterion_main!(benches);
