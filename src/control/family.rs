//! The controller family the operator chooses from (spec §5), by stable name.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Which rows a controller's QP carries. The names are stable: profiles, scripts, recordings
/// and the console use them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// CLF-QP (17): the CLF condition with no slack, no other rows.
    ClfQp,
    /// CLF-QP with constraints (23)/(24): relaxed CLF, input bounds.
    ClfQpConstrained,
    /// CBF-CLF-QP (31): relaxed CLF, CBF, input bounds.
    CbfClfQp,
    /// CBF-CLF-QP plus nominal model constraints (acceleration limit).
    CbfClfQpConstrained,
    /// Robust CLF-QP with constraints (59): robust CLF, input bounds.
    RobustClfQp,
    /// Robust CBF-CLF-QP: robust CLF, robust CBF, input bounds.
    RobustCbfClfQp,
    /// Robust CBF-CLF-QP with robust constraints (85).
    RobustCbfClfQpRobustConstraints,
}

/// How the model constraints (the acceleration limit) enter a controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConstraintRows {
    /// No acceleration-limit rows.
    None,
    /// The nominal limit `±μ ≤ a_max`: two rows per output.
    Nominal,
    /// The limit on the true `ÿ`, robustified over the uncertainty vertices (74)–(84): four rows for the cart.
    Robust,
}

impl ControllerKind {
    /// Every controller of the family, from CLF-QP (17) to the robust one with constraints (85).
    pub const ALL: [ControllerKind; 7] = [
        ControllerKind::ClfQp,
        ControllerKind::ClfQpConstrained,
        ControllerKind::CbfClfQp,
        ControllerKind::CbfClfQpConstrained,
        ControllerKind::RobustClfQp,
        ControllerKind::RobustCbfClfQp,
        ControllerKind::RobustCbfClfQpRobustConstraints,
    ];

    /// The stable kebab-case name (`clf-qp`, …) that profiles, recordings and the console use.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::ClfQp => "clf-qp",
            ControllerKind::ClfQpConstrained => "clf-qp-constrained",
            ControllerKind::CbfClfQp => "cbf-clf-qp",
            ControllerKind::CbfClfQpConstrained => "cbf-clf-qp-constrained",
            ControllerKind::RobustClfQp => "robust-clf-qp",
            ControllerKind::RobustCbfClfQp => "robust-cbf-clf-qp",
            ControllerKind::RobustCbfClfQpRobustConstraints => "robust-cbf-clf-qp-robust-constraints",
        }
    }

    /// Robust CLF (and CBF, where present) rows.
    pub fn is_robust(self) -> bool {
        matches!(
            self,
            ControllerKind::RobustClfQp
                | ControllerKind::RobustCbfClfQp
                | ControllerKind::RobustCbfClfQpRobustConstraints
        )
    }

    /// The CLF row carries the slack δ (all but CLF-QP (17)).
    pub fn has_slack(self) -> bool {
        self != ControllerKind::ClfQp
    }

    /// The QP carries barrier rows: the CBF condition, or the sampled decay and stop rows.
    pub fn has_barrier(self) -> bool {
        matches!(
            self,
            ControllerKind::CbfClfQp
                | ControllerKind::CbfClfQpConstrained
                | ControllerKind::RobustCbfClfQp
                | ControllerKind::RobustCbfClfQpRobustConstraints
        )
    }

    /// The QP carries the `u_min`/`u_max` rows (all but CLF-QP (17)).
    pub fn has_input_bounds(self) -> bool {
        self != ControllerKind::ClfQp
    }

    /// How the acceleration limit `|ÿ| ≤ a_max` enters: only the two constrained controllers carry it.
    pub fn constraint_rows(self) -> ConstraintRows {
        match self {
            ControllerKind::CbfClfQpConstrained => ConstraintRows::Nominal,
            ControllerKind::RobustCbfClfQpRobustConstraints => ConstraintRows::Robust,
            _ => ConstraintRows::None,
        }
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown controller name, with the names that exist.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{0}` (expected one of: {list})", list = ControllerKind::ALL.map(|k| k.name()).join(", "))]
pub struct UnknownController(pub String);

impl FromStr for ControllerKind {
    type Err = UnknownController;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ControllerKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| UnknownController(s.to_string()))
    }
}
