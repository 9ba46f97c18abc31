//! The crate layout's rule, checked on the real dependency graph: the model and the control laws
//! know nothing of processes or transport. `cargo tree` of each pure crate names none of the
//! transport, process or plotting crates, nor the Monte-Carlo generator, and `plant` stays
//! within its budget of packages (`docs/architecture.md`, `docs/performance.md`).

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

const PURE_CRATES: [&str; 6] = [
    "plant",
    "controller",
    "scenario",
    "metrics",
    "runner",
    "pso",
];

const FORBIDDEN: [&str; 7] = [
    "iceoryx2",
    "bus",
    "rt",
    "supervisor",
    "clap",
    "plotters",
    "libc",
];

/// The Monte-Carlo generator: the swarm draws its own numbers, the model crates none.
const RANDOM: [&str; 2] = ["rand", "rand_chacha"];

/// Every package below the plant today (13 of nalgebra, 15 of toml, serde and thiserror with
/// their derives, and scenario): a new dependency of the model is a decision that updates this
/// budget and the build figures in `docs/performance.md`.
const PLANT_PACKAGE_BUDGET: usize = 29;

/// The names of the packages `cargo tree` lists below `krate`, normal dependencies only.
fn dependencies_of(krate: &str) -> BTreeSet<String> {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(env!("CARGO"))
        .current_dir(&workspace)
        .args(["tree", "--offline", "--locked", "-e", "normal"])
        .args(["--prefix", "none", "--format", "{p}", "-p", krate])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {krate}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let listing = String::from_utf8(out.stdout).expect("cargo tree prints UTF-8");
    let names: BTreeSet<String> = listing
        .lines()
        .filter_map(|line| line.split_whitespace().next())
        .map(str::to_owned)
        .collect();
    assert!(names.contains(krate), "{krate} missing from its own tree");
    names.into_iter().filter(|name| name != krate).collect()
}

#[test]
fn the_model_and_the_laws_pull_no_transport_process_or_plotting_crate() {
    for krate in PURE_CRATES {
        let deps = dependencies_of(krate);
        let random = if krate == "pso" { &[][..] } else { &RANDOM[..] };
        let found: Vec<&str> = FORBIDDEN
            .iter()
            .chain(random)
            .copied()
            .filter(|name| deps.contains(*name))
            .collect();
        assert!(found.is_empty(), "{krate} depends on {found:?}");
    }
}

#[test]
fn the_plant_stays_within_its_package_budget() {
    let deps = dependencies_of("plant");
    assert!(deps.contains("nalgebra") && deps.contains("scenario"));
    assert!(
        deps.len() <= PLANT_PACKAGE_BUDGET,
        "plant pulls {} packages, budget {PLANT_PACKAGE_BUDGET}: {deps:?}",
        deps.len()
    );
}

#[test]
fn the_tuner_alone_draws_monte_carlo_scenarios() {
    assert!(dependencies_of("tuner").contains("rand_chacha"));
}
