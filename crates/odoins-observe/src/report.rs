//! [`ObservabilityReport`]: everything one analysis found.

use odoins_odometer::{OdometerTriple, State};
use serde::{Deserialize, Serialize};

use crate::detect::{Segment, SegmentKind, Thresholds};
use crate::metrics::{GroupMetric, StateGroup};
use crate::pwcs::LocalCheck;
use crate::verdict::Verdict;

/// Everything the analysis found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservabilityReport {
    /// Detected TYPE1/2/3 segments, in time order.
    pub segments: Vec<Segment>,
    /// The detection thresholds used.
    pub thresholds: Thresholds,
    /// Linear-independence metrics per state group.
    pub metrics: Vec<GroupMetric>,
    /// Per-state verdicts (Theorem 1).
    pub verdicts: Vec<Verdict>,
    /// The four triples `[k αz αx]` no NHC-consistent drive distinguishes,
    /// around the nominal installation (corrected set; see `odoins_odometer`).
    pub indistinguishable_set: [OdometerTriple; 4],
    /// The local PWCS cross-check; `None` when the drive has no constant-attitude
    /// segment to start its linearisation from (`disagreements` then says so).
    pub local: Option<LocalCheck>,
    /// Where the global verdicts and the local ranking disagree.
    pub disagreements: Vec<String>,
}

impl ObservabilityReport {
    /// The verdict for a state.
    pub fn verdict(&self, state: State) -> Option<&Verdict> {
        self.verdicts.iter().find(|v| v.state == state)
    }
    /// Segments of one kind.
    pub fn segments_of(&self, kind: SegmentKind) -> impl Iterator<Item = &Segment> {
        self.segments.iter().filter(move |s| s.kind == kind)
    }
    /// The metric of one group.
    pub fn metric(&self, group: StateGroup) -> Option<&GroupMetric> {
        self.metrics.iter().find(|m| m.group == group)
    }
}
