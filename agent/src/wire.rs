//! What actors and the learner exchange: superpoint features as tensors (here), and the
//! trajectory records (`foundobj.v1.Trajectory`), whose checked decoding is
//! [`foundobj_trajectory::record`] (re-exported).

use foundobj_proto::arrays::{f32_bytes, f32_values};
use tch::{Device, Kind, Tensor};

use crate::{AgentError, Result};

pub use foundobj_trajectory::record::{RecordLimits, trajectory_from_record, trajectory_record};
use foundobj_trajectory::timing::{reported_seconds, score_timing, score_timing_back};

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
        server: Some(score_timing(&t.server)),
    }
}

/// The timing an actor reported, each value through [`reported_seconds`].
pub fn timing_from_record(r: &foundobj_proto::v1::RolloutTiming) -> crate::rollout::RolloutTiming {
    crate::rollout::RolloutTiming {
        policy_s: reported_seconds(r.policy_s),
        reward_s: reported_seconds(r.reward_s),
        prepare_s: reported_seconds(r.prepare_s),
        task_wait_s: reported_seconds(r.task_wait_s),
        submit_s: reported_seconds(r.submit_s),
        server: r.server.as_ref().map(score_timing_back).unwrap_or_default(),
    }
}
