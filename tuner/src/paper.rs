//! The paper's published figures, kept as cited reference data (`tuner/data/paper.toml`).

use serde::Deserialize;

const PAPER_TOML: &str = include_str!("../data/paper.toml");

/// One controller's column of Table VII or VIII.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperColumn {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub yaw: f64,
    /// `U1..U4`, one unspecified statistic each.
    pub u: [f64; 4],
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperTable {
    pub astsmc: PaperColumn,
    pub bsmc: PaperColumn,
    pub pid: PaperColumn,
}

impl PaperTable {
    pub fn column(&self, controller: controller::ControllerKind) -> &PaperColumn {
        match controller {
            controller::ControllerKind::Astsmc => &self.astsmc,
            controller::ControllerKind::Bsmc => &self.bsmc,
            controller::ControllerKind::Pid => &self.pid,
        }
    }
}

/// One row of Table I or II.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PsoRow {
    pub particles: u32,
    pub iterations: u32,
    pub minutes: f64,
    pub first_gbest: f64,
    pub last_gbest: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Paper {
    /// Parameter variation (+50 % mass).
    pub table_vii: PaperTable,
    /// Disturbance rejection.
    pub table_viii: PaperTable,
    /// PSO of the attitude gains.
    pub table_i: Vec<PsoRow>,
    /// PSO of the position gains.
    pub table_ii: Vec<PsoRow>,
}

impl Paper {
    pub fn get() -> Paper {
        toml::from_str(PAPER_TOML).expect("the embedded paper data parses")
    }

    /// The table for a built-in scenario, if the paper has one.
    pub fn table_for(&self, scenario: &str) -> Option<&PaperTable> {
        match scenario {
            // Table VII under either reading of "+50 % mass" (docs/model.md).
            "mass" | "mass-inertial" => Some(&self.table_vii),
            "disturbance" => Some(&self.table_viii),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_data_is_complete() {
        let p = Paper::get();
        assert_eq!(p.table_vii.bsmc.y, 26.14);
        assert_eq!(p.table_viii.pid.u[1], 2.1);
        assert_eq!(p.table_i.len(), 5);
        assert_eq!(p.table_ii[0].last_gbest, 63.1375);
    }
}
