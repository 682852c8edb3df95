//! Trajectory records on the wire (`foundobj.v1.Trajectory`): encoding on the actor, and on
//! the learner a decoding that checks every index and length against the scene and the
//! policy sizes, so that a malformed submission is refused with a reason instead of reaching
//! the PPO step.

use foundobj_proto::arrays::{f32_bytes, f32_values, u32_bytes, u32_values};
use foundobj_proto::v1 as pb;
use foundobj_scoring::RewardVerdict;

use crate::trajectory::{MergeStep, SeedStep, Trajectory};

/// A record that does not fit its scene or the policy.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trajectory record: {0}")]
pub struct RecordError(pub String);

/// Result with [`RecordError`].
pub type Result<T> = std::result::Result<T, RecordError>;

/// The record of `t` (its scene index is implied by the task).
pub fn trajectory_record(t: &Trajectory) -> pb::Trajectory {
    pb::Trajectory {
        anchor: t.anchor,
        seed: Some(pb::SeedStepRecord {
            candidates: u32_bytes(t.seed.candidates.iter().copied()).into(),
            action: t.seed.action as u32,
            log_prob: t.seed.log_prob,
            value: t.seed.value,
        }),
        merges: t
            .merges
            .iter()
            .map(|m| pb::MergeStepRecord {
                region: u32_bytes(m.region.iter().copied()).into(),
                neighbours: u32_bytes(m.neighbours.iter().copied()).into(),
                actions: flag_bytes(&m.actions).into(),
                log_probs: f32_bytes(m.log_probs.iter().copied()).into(),
                value: m.value,
            })
            .collect(),
        rewards: f32_bytes(t.rewards.iter().copied()).into(),
        dones: flag_bytes(&t.dones).into(),
        region: u32_bytes(t.region.iter().copied()).into(),
        verdict: t.verdict.map(|v| pb::VerdictRecord {
            success: v.success,
            semantic_ok: v.semantic_ok,
            geometric_ok: v.geometric_ok,
            cost: v.cost,
            s3d: v.s3d,
            success_at_default: v.success_at_default,
        }),
        success_at_default: t.success_at_default,
    }
}

/// What a decoded record must agree with.
#[derive(Debug, Clone, Copy)]
pub struct RecordLimits {
    /// Superpoints of the scene.
    pub num_superpoints: usize,
    /// Seed candidates per seed step (the seed policy's size).
    pub seed_candidates: usize,
    /// Neighbour slots per merge step (the merge policy's size).
    pub merge_neighbours: usize,
    /// Most steps per trajectory, the seed step included.
    pub max_steps: usize,
}

fn bad(what: String) -> RecordError {
    RecordError(what)
}

fn ids(field: &str, bytes: &[u8], limits: &RecordLimits) -> Result<Vec<u32>> {
    let values =
        u32_values(bytes).ok_or_else(|| bad(format!("`{field}` is not a whole number of u32")))?;
    if let Some(&v) = values
        .iter()
        .find(|&&v| v as usize >= limits.num_superpoints)
    {
        return Err(bad(format!(
            "`{field}` names superpoint {v}, but the scene has {}",
            limits.num_superpoints
        )));
    }
    Ok(values)
}

fn floats(field: &str, bytes: &[u8], len: usize) -> Result<Vec<f32>> {
    let values =
        f32_values(bytes).ok_or_else(|| bad(format!("`{field}` is not a whole number of f32")))?;
    if values.len() != len {
        return Err(bad(format!(
            "`{field}` has {} values, expected {len}",
            values.len()
        )));
    }
    if values.iter().any(|v| v.is_nan()) {
        return Err(bad(format!("`{field}` holds NaN")));
    }
    Ok(values)
}

/// One byte, 0 or 1, per flag (the encoding [`flags`] checks).
fn flag_bytes(values: &[bool]) -> Vec<u8> {
    values.iter().map(|&b| u8::from(b)).collect()
}

fn flags(field: &str, bytes: &[u8], len: usize) -> Result<Vec<bool>> {
    if bytes.len() != len || bytes.iter().any(|&b| b > 1) {
        return Err(bad(format!("`{field}` must be {len} bytes of 0 or 1")));
    }
    Ok(bytes.iter().map(|&b| b == 1).collect())
}

/// Decodes and checks a record of scene index `scene`.
pub fn trajectory_from_record(
    record: &pb::Trajectory,
    scene: usize,
    limits: &RecordLimits,
) -> Result<Trajectory> {
    if record.anchor as usize >= limits.num_superpoints {
        return Err(bad(format!("anchor {} out of range", record.anchor)));
    }
    let seed = record
        .seed
        .as_ref()
        .ok_or_else(|| bad("no seed step".into()))?;
    let candidates = ids("seed.candidates", &seed.candidates, limits)?;
    if candidates.len() != limits.seed_candidates {
        return Err(bad(format!(
            "{} seed candidates, the seed policy takes {}",
            candidates.len(),
            limits.seed_candidates
        )));
    }
    if seed.action as usize >= candidates.len() || !seed.log_prob.is_finite() {
        return Err(bad(format!(
            "seed action {} of {} candidates (log-prob {})",
            seed.action,
            candidates.len(),
            seed.log_prob
        )));
    }
    let steps = 1 + record.merges.len();
    if steps > limits.max_steps {
        return Err(bad(format!(
            "{steps} steps, at most {} allowed",
            limits.max_steps
        )));
    }
    let merges = record
        .merges
        .iter()
        .map(|m| {
            let region = ids("merge.region", &m.region, limits)?;
            let neighbours = ids("merge.neighbours", &m.neighbours, limits)?;
            if region.is_empty() || neighbours.len() != limits.merge_neighbours {
                return Err(bad(format!(
                    "merge step with a region of {} and {} neighbour slots (the merge policy takes {})",
                    region.len(),
                    neighbours.len(),
                    limits.merge_neighbours
                )));
            }
            let tokens = neighbours.len() + 1;
            Ok(MergeStep {
                region,
                neighbours,
                actions: flags("merge.actions", &m.actions, tokens)?,
                log_probs: floats("merge.log_probs", &m.log_probs, tokens)?,
                value: m.value,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let rewards = floats("rewards", &record.rewards, steps)?;
    let dones = flags("dones", &record.dones, steps)?;
    if !dones.last().copied().unwrap_or(false) {
        return Err(bad("the last step is not marked done".into()));
    }
    Ok(Trajectory {
        scene,
        anchor: record.anchor,
        seed: SeedStep {
            candidates,
            action: seed.action as usize,
            log_prob: seed.log_prob,
            value: seed.value,
        },
        merges,
        rewards,
        dones,
        region: ids("region", &record.region, limits)?,
        verdict: record.verdict.map(|v| RewardVerdict {
            success: v.success,
            semantic_ok: v.semantic_ok,
            geometric_ok: v.geometric_ok,
            cost: v.cost,
            s3d: v.s3d,
            success_at_default: v.success_at_default,
        }),
        success_at_default: record.success_at_default,
    })
}
