//! The hot loops allocate nothing: plant step, controller update and the whole offline episode
//! are run under a global allocator that counts.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use controller::{AnyController, ControlInput, Controller, ControllerKind, Gains, Trajectory};
use plant::Plant;
use scenario::Scenario;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    f();
    ALLOCATIONS.load(Ordering::SeqCst) - before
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
}
