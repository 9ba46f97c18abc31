//! The model alone, open loop: hover thrust plus a short roll torque pulse, printed as CSV, to
//! compare with another simulator. Depends on `plant` and `scenario` only.
//!
//! `cargo run --release -p plant --example open_loop > open-loop.csv`

use nalgebra::Vector3;
use plant::{Plant, Wrench, attitude};
use scenario::Scenario;

fn main() -> Result<(), scenario::ConfigError> {
    let scenario = Scenario::builtin("nominal")?.with_duration(2.0)?;
    let vehicle = scenario.plant_vehicle();
    let mut plant = Plant::for_scenario(&scenario);
    let hover = vehicle.mass_kg * vehicle.gravity_m_s2;
    let dt = scenario.dt_s;
    println!("t_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad");
    for k in 0..scenario.steps() {
        let t = k as f64 * dt;
        // 10 mN m of roll torque for the first 0.1 s, then none.
        let roll = if t < 0.1 { 0.01 } else { 0.0 };
        plant.step(t, dt, &Wrench::new(hover, Vector3::new(roll, 0.0, 0.0)));
        let s = plant.state();
        let e = attitude::euler_rad(&s.attitude);
        let p = s.position_m;
        println!(
            "{:.3},{},{},{},{},{},{}",
            t + dt,
            p.x,
            p.y,
            p.z,
            e.x,
            e.y,
            e.z
        );
    }
    Ok(())
}
