//! `recovered: K/N` tables of a series of trials.

use super::*;

/// `recovered: K/N` tables of a series of trials, per process.
pub fn table(results: &[TrialResult]) -> String {
    use plots::Align::{Left, Right};
    use std::fmt::Write as _;
    let mut table = plots::Table::new(&[
        ("process", Left),
        ("signal", Left),
        ("trials", Right),
        ("failsafe in time", Right),
        ("recovery median / max [s]", Right),
        ("samples lost", Right),
        ("unaccounted", Right),
        ("restarts ok", Right),
        ("left behind", Right),
        ("recovered", Right),
    ]);
    for target in Target::ALL {
        let rs: Vec<&TrialResult> = results.iter().filter(|r| r.target == target).collect();
        if rs.is_empty() {
            continue;
        }
        let failsafe = if target == Target::Controller {
            let ok = rs
                .iter()
                .filter(|r| {
                    r.checks
                        .iter()
                        .any(|c| c.name.starts_with("failsafe") && c.ok)
                })
                .count();
            format!("{ok}/{}", rs.len())
        } else {
            "—".into()
        };
        let mut rec: Vec<f64> = rs
            .iter()
            .flat_map(|r| r.recovered_after_s.iter().copied())
            .collect();
        rec.sort_by(f64::total_cmp);
        let recovery = if rec.is_empty() {
            "—".into()
        } else {
            format!("{:.2} / {:.2}", rec[rec.len() / 2], rec[rec.len() - 1])
        };
        table.row([
            target.name().to_string(),
            format!("{:?}", rs[0].fault),
            rs.len().to_string(),
            failsafe,
            recovery,
            rs.iter().map(|r| r.samples_lost).sum::<u64>().to_string(),
            rs.iter()
                .map(|r| r.samples_unaccounted)
                .sum::<i64>()
                .to_string(),
            format!(
                "{}/{}",
                rs.iter().map(|r| r.restarts_ok).sum::<u32>(),
                rs.iter().map(|r| r.restarts).sum::<u32>()
            ),
            rs.iter()
                .map(|r| r.leaked_processes.len() + r.leaked_files.len())
                .sum::<usize>()
                .to_string(),
            format!("{}/{}", rs.iter().filter(|r| r.ok).count(), rs.len()),
        ]);
    }
    let mut out = table.markdown();
    for target in Target::ALL {
        let rs: Vec<&TrialResult> = results.iter().filter(|r| r.target == target).collect();
        if !rs.is_empty() {
            let _ = writeln!(
                out,
                "\n{}: recovered: {}/{}",
                target.name(),
                rs.iter().filter(|r| r.ok).count(),
                rs.len()
            );
        }
    }
    out
}
