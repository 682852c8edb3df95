//! Generalised advantage estimation per trajectory (REFERENCE §2.6).
//!
//! `δ_t = r_t + γ·V_{t+1}·(1 − done_t) − V_t` with `V` after the last step taken as 0 (a
//! step-limit truncation counts as terminal, as in the reference), `A_t = δ_t +
//! γλ·(1 − done_t)·A_{t+1}`, value target `V_t + A_t`.

/// Advantages and value targets of one trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Gae {
    /// `A_t`.
    pub advantages: Vec<f32>,
    /// `V_t + A_t`.
    pub targets: Vec<f32>,
}

/// GAE over one trajectory's `rewards`, `values` and `dones` (equal lengths).
pub fn gae(rewards: &[f32], values: &[f32], dones: &[bool], gamma: f32, lambda: f32) -> Gae {
    assert!(
        rewards.len() == values.len() && values.len() == dones.len(),
        "gae: {} rewards, {} values, {} dones",
        rewards.len(),
        values.len(),
        dones.len()
    );
    let n = rewards.len();
    let mut advantages = vec![0f32; n];
    let mut next_advantage = 0f32;
    for t in (0..n).rev() {
        let live = if dones[t] { 0.0 } else { 1.0 };
        let next_value = if t + 1 < n { values[t + 1] } else { 0.0 };
        let delta = rewards[t] + gamma * next_value * live - values[t];
        next_advantage = delta + gamma * lambda * live * next_advantage;
        advantages[t] = next_advantage;
    }
    let targets = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    Gae {
        advantages,
        targets,
    }
}

/// Normalises `values` in place to zero mean and unit standard deviation (population std,
/// `eps` added to it), as the reference does per memory.
pub fn normalise(values: &mut [f32], eps: f32) {
    if values.is_empty() {
        return;
    }
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = values
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let std = var.sqrt() as f32 + eps;
    for v in values {
        *v = (*v - mean as f32) / std;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_hand_computed_trajectory() {
        // Seed step (−1), two failed merges (−1), a successful merge (+10), γ = λ = 0.9.
        let r = [-1.0, -1.0, -1.0, 10.0];
        let v = [0.5, 1.0, 2.0, 4.0];
        let d = [false, false, false, true];
        let g = gae(&r, &v, &d, 0.9, 0.9);
        // δ3 = 10 − 4 = 6; δ2 = −1 + 0.9·4 − 2 = 0.6; δ1 = −1 + 0.9·2 − 1 = −0.2;
        // δ0 = −1 + 0.9·1 − 0.5 = −0.6.
        // A3 = 6; A2 = 0.6 + 0.81·6 = 5.46; A1 = −0.2 + 0.81·5.46 = 4.2226;
        // A0 = −0.6 + 0.81·4.2226 = 2.820306.
        let expect = [2.820306f32, 4.2226, 5.46, 6.0];
        for (a, e) in g.advantages.iter().zip(expect) {
            assert!((a - e).abs() < 1e-5, "{:?} vs {expect:?}", g.advantages);
        }
        let targets = [3.320306f32, 5.2226, 7.46, 10.0];
        for (t, e) in g.targets.iter().zip(targets) {
            assert!((t - e).abs() < 1e-5);
        }
    }

    #[test]
    fn truncation_is_terminal_and_done_cuts_bootstrapping() {
        // A trajectory cut at the step limit: the last value is not bootstrapped.
        let g = gae(&[-1.0, -1.0], &[3.0, 3.0], &[false, true], 0.9, 0.9);
        assert!((g.advantages[1] - (-4.0)).abs() < 1e-6);
        assert!((g.advantages[0] - (-1.0 + 2.7 - 3.0 + 0.81 * -4.0)).abs() < 1e-6);
        // λ = 0 gives one-step TD errors.
        let g = gae(&[1.0, 2.0], &[0.5, 0.25], &[false, true], 0.5, 0.0);
        assert!((g.advantages[0] - (1.0 + 0.125 - 0.5)).abs() < 1e-6);
    }

    #[test]
    fn normalisation_gives_zero_mean_unit_std() {
        let mut x = [1.0f32, 2.0, 3.0, 6.0];
        normalise(&mut x, 1e-8);
        let mean: f32 = x.iter().sum::<f32>() / 4.0;
        let var: f32 = x.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 4.0;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5);
    }
}
