//! The Python package's payload layouts (`python/quadloop/payload.py`) equal the Rust ones field
//! by field: this test writes every structure's size, alignment, iceoryx2 type name and fields
//! (name, offset, size, type) as JSON, and `python3 -m quadloop.layout --compare` checks its own
//! against them. Needs only a `python3` (the layouts are plain ctypes, no iceoryx2).

use std::path::Path;
use std::process::Command;

use bus::payload::{
    CandidateSample, CommandBody, CommandHeader, CommandSample, EpisodeSample, FitnessSample,
    GainsSample, JobSample, LoopFigures, SCHEMA_VERSION, StateBody, StateHeader, StateSample,
};
use iceoryx2::prelude::ZeroCopySend;
use serde_json::{Value, json};

fn size_of_pointee<F>(_: *const F) -> usize {
    size_of::<F>()
}

/// `std::any::type_name` of the pointee without its module path: `u64`, `[f64; 3]`,
/// `LoopFigures`.
fn type_of_pointee<F>(_: *const F) -> &'static str {
    let name = std::any::type_name::<F>();
    name.rsplit("::").next().expect("a type name")
}

fn payload_type_name<T: ZeroCopySend>() -> Value {
    // SAFETY: type_name only reads a constant.
    json!(unsafe { <T as ZeroCopySend>::type_name() })
}

/// One structure's layout; `$type_name` is its iceoryx2 type name or null.
macro_rules! structure {
    ($t:ty, $type_name:expr; $($field:ident),+ $(,)?) => {{
        let value = std::mem::MaybeUninit::<$t>::uninit();
        let p = value.as_ptr();
        // SAFETY: only field addresses of the uninitialised value are taken, nothing is read.
        let fields: Vec<Value> = vec![$(unsafe {
            json!({
                "name": stringify!($field),
                "offset": std::mem::offset_of!($t, $field),
                "size": size_of_pointee(&raw const (*p).$field),
                "type": type_of_pointee(&raw const (*p).$field),
            })
        }),+];
        (stringify!($t), json!({
            "size": size_of::<$t>(),
            "align": align_of::<$t>(),
            "type_name": $type_name,
            "fields": fields,
        }))
    }};
}

fn rust_layouts() -> Value {
    let structures = [
        structure!(LoopFigures, Value::Null; round_trip_ns, wake_latency_ns, step_ns,
            deadline_misses, missed_ticks, heap_allocations, flags, published),
        structure!(StateHeader, Value::Null; seq, run_id, tick, sim_time_s, dt_s, deadline_ns,
            publish_stamp_ns, mode, flags, mode_since_tick, episode_id, gains_id, loop_figures),
        structure!(StateBody, Value::Null; position_m, velocity_m_s, attitude, body_rate_rad_s,
            rotor_speed_rad_s),
        structure!(StateSample, payload_type_name::<StateSample>(); header, body),
        structure!(CommandHeader, Value::Null; seq, state_seq, state_tick, state_stamp_ns, run_id,
            publish_stamp_ns, compute_ns, heap_allocations, gains_id, flags, published),
        structure!(CommandBody, Value::Null; u, reference_position_m, reference_yaw_rad,
            attitude_setpoint, sigma, alpha, beta),
        structure!(CommandSample, payload_type_name::<CommandSample>(); header, body),
        structure!(GainsSample, payload_type_name::<GainsSample>(); id, controller, reserved,
            values),
        structure!(EpisodeSample, payload_type_name::<EpisodeSample>(); id, gains_id),
        structure!(JobSample, payload_type_name::<JobSample>(); job_id, target, scenario_len,
            effort_weight, base_gains, scenario),
        structure!(CandidateSample, payload_type_name::<CandidateSample>(); job_id, batch, index,
            worker, dims, reserved, values),
        structure!(FitnessSample, payload_type_name::<FitnessSample>(); job_id, batch, index,
            worker, fitness),
    ];
    // The field lists above are complete: the fields tile each structure without a gap, so a
    // field added in Rust but not listed here fails this, before Python is asked.
    for (name, s) in &structures {
        let mut end = 0;
        for f in s["fields"].as_array().unwrap() {
            assert_eq!(
                f["offset"], end,
                "{name}.{}: a gap or a missing field",
                f["name"]
            );
            end = f["offset"].as_u64().unwrap() + f["size"].as_u64().unwrap();
        }
        assert_eq!(s["size"], end, "{name}: fields missing at the end");
    }
    json!({
        "schema_version": SCHEMA_VERSION,
        "structures": structures
            .into_iter()
            .map(|(name, s)| (name.to_string(), s))
            .collect::<serde_json::Map<String, Value>>(),
    })
}

fn compare(file: &Path) -> std::process::Output {
    Command::new("python3")
        .args(["-m", "quadloop.layout", "--compare"])
        .arg(file)
        .env("PYTHONPATH", quadloop_tests::workspace().join("python"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("python3 runs (CI installs it; see python/README.md)")
}

#[test]
fn python_payload_layouts_equal_the_rust_ones() {
    let dir = tempfile::tempdir().unwrap();
    let rust = rust_layouts();
    let file = dir.path().join("layouts.json");
    std::fs::write(&file, serde_json::to_string_pretty(&rust).unwrap()).unwrap();
    let out = compare(&file);
    assert!(
        out.status.success(),
        "Python's layouts differ from Rust's:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("12 structures"), "{said}");

    // The comparison notices a difference: one moved field, one wrong type name.
    let mut doctored = rust.clone();
    doctored["structures"]["CommandHeader"]["fields"][9]["offset"] = json!(76);
    doctored["structures"]["StateSample"]["type_name"] = json!("quadloop.StateSample.v2");
    std::fs::write(&file, doctored.to_string()).unwrap();
    let out = compare(&file);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("CommandHeader field 9"), "{stderr}");
    assert!(stderr.contains("StateSample.type_name"), "{stderr}");
}
