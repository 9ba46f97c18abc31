//! One closed-loop flight in-process, no bus: the ASTSMC on the paper's helix, its ITAE and final
//! error, and the trace as CSV (the same columns as a live flight's `samples.csv`).
//!
//! `cargo run --release -p runner --example fly_helix -- helix.csv`

use controller::{ControllerKind, Gains};
use runner::Trace;
use scenario::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scenario = Scenario::builtin("nominal")?;
    let gains = Gains::load(ControllerKind::Astsmc, None)?;
    let mut trace = Trace::with_capacity(scenario.steps());
    let result = runner::fly(&scenario, &gains, &mut trace);
    println!(
        "{:?}: position ITAE {:.4} m s², attitude ITAE {:.4} s², final error {:.4} m",
        result.outcome,
        result.itae.position_total(),
        result.itae.attitude_total(),
        result.final_position_error_m
    );
    if let Some(path) = std::env::args().nth(1) {
        trace.write_csv(std::path::Path::new(&path))?;
        println!("{} rows in {path}", trace.rows.len());
    }
    Ok(())
}
