//! `tuner paper-gains`: where the paper's ASTSMC gains (Tables III-V) break on our model, by
//! swapping halves with our defaults (the table of `docs/model.md`).

use std::fmt::Write as _;

use controller::Gains;
use controller::gains::AstsmcGains;
use runner::{EpisodeResult, Outcome, fly};
use scenario::{BUILTIN_NAMES, Scenario};

use crate::TunerError;
use crate::fitness::{TUNED, astsmc};

/// One cell: how the episode ended, and its position ITAE (eq. 35) if it completed.
pub fn cell(r: &EpisodeResult) -> String {
    match r.outcome {
        Outcome::Completed => format!("completes, ITAE {:.3}", r.itae.position_total()),
        Outcome::Diverged { at_s, .. } => format!("diverges, {at_s:.1} s"),
    }
}

/// The rows of the swap-halves table: the paper's gains, each half of them with our other half,
/// and the paper's with a 30° tilt limit.
pub fn rows() -> Result<Vec<(&'static str, AstsmcGains)>, TunerError> {
    let paper = astsmc(&Gains::load(TUNED, Some("paper"))?).expect("ASTSMC gains");
    let ours = astsmc(&Gains::load(TUNED, None)?).expect("ASTSMC gains");
    let mut tilted = paper;
    tilted.limits.max_tilt_deg = 30.0;
    Ok(vec![
        ("ours (position and attitude)", ours),
        ("paper (position and attitude)", paper),
        (
            "paper position, our attitude",
            AstsmcGains {
                attitude: ours.attitude,
                ..paper
            },
        ),
        (
            "our position, paper attitude",
            AstsmcGains {
                attitude: paper.attitude,
                ..ours
            },
        ),
        ("paper, tilt limited to 30°", tilted),
    ])
}

/// The table, markdown, every built-in scenario a column.
pub fn table() -> Result<String, TunerError> {
    let scenarios = BUILTIN_NAMES
        .iter()
        .map(|n| Scenario::builtin(n))
        .collect::<Result<Vec<_>, _>>()?;
    let mut md = String::from("| ASTSMC gains |");
    for n in BUILTIN_NAMES {
        let _ = write!(md, " {n} |");
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(BUILTIN_NAMES.len()));
    md.push('\n');
    for (label, gains) in rows()? {
        let _ = write!(md, "| {label} |");
        for s in &scenarios {
            let _ = write!(md, " {} |", cell(&fly(s, &Gains::Astsmc(gains), &mut ())));
        }
        md.push('\n');
    }
    Ok(md)
}
