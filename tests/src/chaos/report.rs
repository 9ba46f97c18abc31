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
            left_behind(&rs),
            passed(&rs),
        ]);
    }
    let mut out = if results.iter().any(|r| !r.target.is_launch_fault()) {
        table.markdown()
    } else {
        String::new()
    };
    if results.iter().any(|r| r.target.is_launch_fault()) {
        if !out.is_empty() {
            out.push('\n');
        }
        out.push_str(&launch_table(results));
    }
    for target in Target::EVERY {
        let rs: Vec<&TrialResult> = results.iter().filter(|r| r.target == target).collect();
        if !rs.is_empty() {
            let _ = writeln!(
                out,
                "\n{}: {}: {}",
                target.name(),
                verdict_word(target),
                passed(&rs)
            );
        }
    }
    out
}

/// The launch faults: what happened (each outcome and how often), the figures, and the verdict.
fn launch_table(results: &[TrialResult]) -> String {
    use plots::Align::{Left, Right};
    let mut table = plots::Table::new(&[
        ("fault", Left),
        ("trials", Right),
        ("outcome", Left),
        ("figures: median / max", Left),
        ("left behind", Right),
        ("result", Right),
    ]);
    for target in Target::EVERY.into_iter().filter(|t| t.is_launch_fault()) {
        let rs: Vec<&TrialResult> = results.iter().filter(|r| r.target == target).collect();
        if rs.is_empty() {
            continue;
        }
        let mut outcomes: Vec<(String, usize)> = Vec::new();
        let mut names: Vec<&str> = Vec::new();
        for r in &rs {
            match outcomes.iter_mut().find(|(o, _)| *o == r.outcome) {
                Some((_, n)) => *n += 1,
                None => outcomes.push((r.outcome.clone(), 1)),
            }
            for (n, _) in &r.figures {
                if !names.contains(&n.as_str()) {
                    names.push(n);
                }
            }
        }
        let figures: Vec<String> = names
            .iter()
            .map(|name| {
                let mut v: Vec<f64> = rs
                    .iter()
                    .flat_map(|r| r.figures.iter().filter(|(n, _)| n == name).map(|f| f.1))
                    .collect();
                v.sort_by(f64::total_cmp);
                format!("{name} {:.1} / {:.1}", v[v.len() / 2], v[v.len() - 1])
            })
            .collect();
        table.row([
            target.name().to_string(),
            rs.len().to_string(),
            outcomes
                .iter()
                .map(|(o, n)| format!("{n}× {o}"))
                .collect::<Vec<_>>()
                .join("; "),
            figures.join("; "),
            left_behind(&rs),
            format!("{} {}", verdict_word(target), passed(&rs)),
        ]);
    }
    table.markdown()
}

/// What a trial of `target` must end in: `refused` or `recovered`.
fn verdict_word(target: Target) -> &'static str {
    if target.must_be_refused() {
        "refused"
    } else {
        "recovered"
    }
}

/// `K/N`: of the trials, how many passed.
fn passed(rs: &[&TrialResult]) -> String {
    format!("{}/{}", rs.iter().filter(|r| r.ok).count(), rs.len())
}

/// The processes and files the trials left behind, all told.
fn left_behind(rs: &[&TrialResult]) -> String {
    rs.iter()
        .map(|r| r.leaked_processes.len() + r.leaked_files.len())
        .sum::<usize>()
        .to_string()
}
