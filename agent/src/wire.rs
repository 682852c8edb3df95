//! What actors and the learner exchange: superpoint features as tensors (here), and the
//! trajectory records (`foundobj.v1.Trajectory`), whose checked decoding is
//! [`foundobj_trajectory::record`] (re-exported).

use foundobj_proto::arrays::{f32_bytes, f32_values};
use tch::{Device, Kind, Tensor};

use crate::{AgentError, Result};

pub use foundobj_trajectory::record::{RecordLimits, trajectory_from_record, trajectory_record};

/// Superpoint features `[K, d]` as little-endian f32 bytes (row-major).
pub fn features_record(features: &Tensor) -> Vec<u8> {
    let flat: Vec<f32> = Vec::try_from(
        features
            .detach()
            .to_device(Device::Cpu)
            .to_kind(Kind::Float)
            .contiguous()
            .view([-1]),
    )
    .expect("a float tensor converts to Vec<f32>");
    f32_bytes(flat)
}

/// Features `[num_superpoints, dim]` from little-endian f32 bytes, checked for size and NaN.
pub fn features_from_record(bytes: &[u8], num_superpoints: usize, dim: usize) -> Result<Tensor> {
    let values = f32_values(bytes).ok_or_else(|| {
        bad_task(format!(
            "features: {} bytes, not whole f32 values",
            bytes.len()
        ))
    })?;
    if values.len() != num_superpoints * dim {
        return Err(bad_task(format!(
            "features: {} values, expected {num_superpoints} superpoints × {dim}",
            values.len()
        )));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(bad_task("features hold NaN or infinity".into()));
    }
    Ok(Tensor::from_slice(&values).view([num_superpoints as i64, dim as i64]))
}

fn bad_task(what: String) -> AgentError {
    AgentError::Record(format!("rollout task: {what}"))
}

/// A task's [`RolloutTiming`](crate::rollout::RolloutTiming) as its record.
pub fn timing_record(t: &crate::rollout::RolloutTiming) -> foundobj_proto::v1::RolloutTiming {
    foundobj_proto::v1::RolloutTiming {
        policy_s: t.policy_s,
        reward_s: t.reward_s,
        prepare_s: t.prepare_s,
        task_wait_s: t.task_wait_s,
        submit_s: t.submit_s,
        server: Some(foundobj_proto::v1::ScoreTiming {
            queue_s: t.server.queue_s,
            eligibility_s: t.server.eligibility_s,
            center_field_s: t.server.center_field_s,
            cut_cost_s: t.server.cut_cost_s,
        }),
    }
}

/// The timing an actor reported; a value that is not a finite, non-negative number of
/// seconds counts as 0 (timing is reported, never trusted with the run).
pub fn timing_from_record(r: &foundobj_proto::v1::RolloutTiming) -> crate::rollout::RolloutTiming {
    let seconds = |v: f64| if v.is_finite() && v >= 0.0 { v } else { 0.0 };
    crate::rollout::RolloutTiming {
        policy_s: seconds(r.policy_s),
        reward_s: seconds(r.reward_s),
        prepare_s: seconds(r.prepare_s),
        task_wait_s: seconds(r.task_wait_s),
        submit_s: seconds(r.submit_s),
        server: r
            .server
            .as_ref()
            .map_or_else(foundobj_scoring::ScorePhases::default, |t| {
                foundobj_scoring::ScorePhases {
                    queue_s: seconds(t.queue_s),
                    eligibility_s: seconds(t.eligibility_s),
                    center_field_s: seconds(t.center_field_s),
                    cut_cost_s: seconds(t.cut_cost_s),
                }
            }),
    }
}
