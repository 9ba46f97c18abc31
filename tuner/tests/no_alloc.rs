//! The hot loops allocate nothing: plant step, controller update and the whole offline episode
//! are run under a global allocator that counts.

use controller::{AnyController, ControlInput, Controller, ControllerKind, Gains, Trajectory};
use plant::Plant;
use scenario::Scenario;

// Counted per thread: the test harness's own thread may allocate while the loop runs (4
// allocations were counted once, process-wide, on a loaded machine).
#[global_allocator]
static GLOBAL: rt::CountingAllocator = rt::CountingAllocator;

fn allocations_during(f: impl FnOnce()) -> u64 {
    let before = rt::allocations();
    f();
    rt::allocations() - before
}

// One test function so that no other test thread allocates while we count.
#[test]
fn plant_step_controller_update_and_episode_do_not_allocate() {
    for name in scenario::BUILTIN_NAMES {
        let scenario = Scenario::builtin(name).unwrap();
        let trajectory = Trajectory::new(scenario.reference);
        for kind in ControllerKind::ALL {
            let gains = Gains::load(kind, None).unwrap();
            let mut plant = Plant::for_scenario(&scenario);
            let mut controller = AnyController::new(&gains, &scenario.vehicle);
            let n = allocations_during(|| {
                for k in 0..2000 {
                    let t = k as f64 * scenario.dt_s;
                    let state = *plant.state();
                    let reference = trajectory.sample(t);
                    let out = controller.update(&ControlInput {
                        t_s: t,
                        dt_s: scenario.dt_s,
                        state: &state,
                        reference: &reference,
                    });
                    plant.step(t, scenario.dt_s, &out.wrench);
                }
            });
            assert_eq!(n, 0, "{kind} on {name}: {n} allocations in the loop");
            let n = allocations_during(|| {
                let result = runner::fly(&scenario, &gains, &mut ());
                assert!(!result.failed());
            });
            assert_eq!(n, 0, "{kind} on {name}: {n} allocations in an episode");
        }
    }
    // The counter works: a Vec allocates.
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);

    // docs/pipeline.md: iceoryx2 0.10 allocates once per loaned sample, so each published state
    // or command costs one allocation (our code none). Measured: exactly one per sample, for
    // every count tried; the loop processes publish this number as their heap figures.
    let domain = bus::Domain::new(&format!("noalloc{}", std::process::id())).unwrap();
    {
        let node = bus::Bus::open(&domain, "noalloc").unwrap();
        let states = node.outbox::<bus::StateSample>().unwrap();
        let commands = node.outbox::<bus::CommandSample>().unwrap();
        let _subscriber = node.inbox::<bus::StateSample>(bus::Depth::Every).unwrap();
        // The first sends may set up the ports' pools; count from a warm start, as a loop does.
        for _ in 0..10 {
            states.send(&bus::StateSample::default()).unwrap();
        }
        for samples in [1usize, 100, 1000] {
            let n = allocations_during(|| {
                for _ in 0..samples {
                    states.send(&bus::StateSample::default()).unwrap();
                    commands.send(&bus::CommandSample::default()).unwrap();
                }
            });
            assert_eq!(
                n,
                2 * samples as u64,
                "{n} allocations for {samples} states and commands"
            );
        }
    }
    let _ = bus::cleanup::remove_leftovers(&domain);
    assert!(
        bus::cleanup::domain_files(&domain).is_empty(),
        "nothing left in /dev/shm"
    );
}
