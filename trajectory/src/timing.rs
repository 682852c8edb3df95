//! The seconds by phase that travel with a reward server's answers (`foundobj.v1.ScoreTiming`)
//! and, inside an actor's submission, to the learner's `metrics.csv`. Reported, never trusted
//! with the run: a value that is not a finite, non-negative number of seconds reads as 0.

use foundobj_proto::v1 as pb;
use foundobj_scoring::ScorePhases;

/// `v` as reported seconds: itself when finite and non-negative, else 0.
pub fn reported_seconds(v: f64) -> f64 {
    if v.is_finite() && v >= 0.0 { v } else { 0.0 }
}

/// A request's phases as their message.
pub fn score_timing(p: &ScorePhases) -> pb::ScoreTiming {
    pb::ScoreTiming {
        queue_s: p.queue_s,
        eligibility_s: p.eligibility_s,
        center_field_s: p.center_field_s,
        cut_cost_s: p.cut_cost_s,
    }
}

/// The phases a message reports, each through [`reported_seconds`].
pub fn score_timing_back(t: &pb::ScoreTiming) -> ScorePhases {
    ScorePhases {
        queue_s: reported_seconds(t.queue_s),
        eligibility_s: reported_seconds(t.eligibility_s),
        center_field_s: reported_seconds(t.center_field_s),
        cut_cost_s: reported_seconds(t.cut_cost_s),
    }
}
