//! `quadloop-bench transport` end to end: two real processes per transport, real iceoryx2,
//! real sockets.

use std::path::Path;
use std::process::Command;

const TRANSPORTS: [&str; 4] = ["iceoryx2-poll", "iceoryx2-event", "unix-datagram", "udp"];

#[test]
fn transport_measures_all_four_and_leaves_nothing_behind() {
    let out = tempfile::tempdir().unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_quadloop-bench"))
        .args(["transport", "--samples", "500", "--warmup", "100", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");

    let text = std::fs::read_to_string(out.path().join("transport.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let transports = json["transports"].as_array().unwrap();
    let names: Vec<&str> = transports
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, TRANSPORTS);
    for t in transports {
        let p = &t["round_trip_ns"];
        assert_eq!(p["count"], 500, "{t}");
        let v: Vec<u64> = ["p50", "p90", "p99", "p999", "max"]
            .iter()
            .map(|k| p[k].as_u64().unwrap())
            .collect();
        assert!(v[0] > 0 && v.windows(2).all(|w| w[0] <= w[1]), "{t}");
        assert!(v[0] < 10_000_000, "a p50 above 10 ms is no round trip: {t}");
        assert!(t["initiator_cpu_ns"].as_u64().unwrap() > 0, "{t}");
        assert!(t["echo_cpu_ns"].as_u64().unwrap() > 0, "{t}");
    }
    for name in TRANSPORTS {
        assert!(out.path().join(format!("transport-{name}.hgrm")).is_file());
    }
    assert!(out.path().join("transport-percentiles.png").is_file());

    let domains: Vec<&str> = transports
        .iter()
        .filter_map(|t| t["domain"].as_str())
        .collect();
    assert_eq!(
        domains.len(),
        2,
        "both iceoryx2 transports name their domain"
    );
    for d in domains {
        let domain = bus::Domain::new(d).unwrap();
        let left = bus::cleanup::domain_files(&domain);
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}

#[test]
fn bad_arguments_exit_with_code_2() {
    for args in [
        &["transport", "--samples", "0"][..],
        &["transport", "--period-us", "-1"],
        &["pipeline", "--duration", "0"],
        &["nonsense"],
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_quadloop-bench"))
            .args(args)
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(2), "{args:?}");
    }
}

/// An `--out` that cannot be the run's directory (a file, a path under a file, a link to
/// nothing, an empty path, a directory that takes no files) is refused before anything is
/// measured, the option named.
#[test]
fn an_out_that_cannot_hold_the_report_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let dangling = dir.path().join("dangling");
    std::os::unix::fs::symlink(dir.path().join("nothing"), &dangling).unwrap();
    let under_file = file.join("sub");
    let file_slash = format!("{}/", file.display());
    let dangling_slash = format!("{}/", dangling.display());
    // Even root cannot make a file in procfs.
    assert!(
        Path::new("/proc/self").exists(),
        "procfs is mounted on /proc"
    );
    let outs = [
        (file.to_str().unwrap(), "not a directory"),
        (under_file.to_str().unwrap(), "not a directory"),
        (file_slash.as_str(), "not a directory"),
        (dangling_slash.as_str(), "link to nothing"),
        (dangling.to_str().unwrap(), "link to nothing"),
        ("", "empty"),
        ("/proc", "cannot write there"),
    ];
    for command in ["transport", "pipeline", "all"] {
        for (out, why) in outs {
            let run = Command::new(env!("CARGO_BIN_EXE_quadloop-bench"))
                .args([command, "--out", out])
                .current_dir(dir.path())
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&run.stderr);
            assert_eq!(run.status.code(), Some(2), "{command} --out {out:?}: {err}");
            assert!(
                err.contains("--out") && err.contains(why),
                "{command} --out {out:?}: {err}"
            );
        }
    }
    // Nothing was written beside them (an empty --out once wrote the report into the current
    // directory).
    let mut left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    left.sort();
    assert_eq!(left, ["a-file", "dangling"]);
}
