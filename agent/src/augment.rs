//! The agent branch's augmentation (REFERENCE §1.7, augmentation A), reproducible from a seed
//! so that the learner can recompute the same features with gradients later.
//!
//! Flip x and y each with probability 0.5, isotropic scale U(0.9, 1.1), rotation about z
//! U(−π, π), then the minimum is shifted to the origin. The reference's random xy shift comes
//! before that final min-shift, which cancels it exactly, so it is not drawn.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Ranges of the augmentation; defaults are the reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Whether to augment at all (false: identity, then the min-shift).
    pub enabled: bool,
    /// Probability of flipping x, and (independently) y (0.5).
    pub flip_probability: f64,
    /// Smallest scale factor (0.9).
    pub scale_min: f32,
    /// Largest scale factor (1.1).
    pub scale_max: f32,
    /// Rotation about z is drawn from U(−max, max), radians (π).
    pub rotation_max: f32,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        AugmentConfig {
            enabled: true,
            flip_probability: 0.5,
            scale_min: 0.9,
            scale_max: 1.1,
            rotation_max: std::f32::consts::PI,
        }
    }
}

/// One drawn augmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Augmentation {
    /// Negate x.
    pub flip_x: bool,
    /// Negate y.
    pub flip_y: bool,
    /// Isotropic scale.
    pub scale: f32,
    /// Rotation about z, radians.
    pub angle: f32,
}

impl Augmentation {
    /// The identity.
    pub fn identity() -> Self {
        Augmentation {
            flip_x: false,
            flip_y: false,
            scale: 1.0,
            angle: 0.0,
        }
    }

    /// Draws an augmentation from `seed` (the same seed always gives the same one).
    pub fn from_seed(seed: u64, config: &AugmentConfig) -> Self {
        if !config.enabled {
            return Self::identity();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let flip_x = rng.random::<f64>() < config.flip_probability;
        let flip_y = rng.random::<f64>() < config.flip_probability;
        let scale = if config.scale_max > config.scale_min {
            rng.random_range(config.scale_min..config.scale_max)
        } else {
            config.scale_min
        };
        let angle = if config.rotation_max > 0.0 {
            rng.random_range(-config.rotation_max..config.rotation_max)
        } else {
            0.0
        };
        Augmentation {
            flip_x,
            flip_y,
            scale,
            angle,
        }
    }

    /// Applies the flips, scale and rotation to a point (the caller min-shifts afterwards).
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let x = if self.flip_x { -p[0] } else { p[0] } * self.scale;
        let y = if self.flip_y { -p[1] } else { p[1] } * self.scale;
        let (s, c) = self.angle.sin_cos();
        [c * x - s * y, s * x + c * y, p[2] * self.scale]
    }

    /// Applies the flips and rotation (no scale) to a normal.
    pub fn apply_normal(&self, n: [f32; 3]) -> [f32; 3] {
        let x = if self.flip_x { -n[0] } else { n[0] };
        let y = if self.flip_y { -n[1] } else { n[1] };
        let (s, c) = self.angle.sin_cos();
        [c * x - s * y, s * x + c * y, n[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_augmentation_and_distances_scale() {
        let config = AugmentConfig::default();
        let a = Augmentation::from_seed(42, &config);
        assert_eq!(a, Augmentation::from_seed(42, &config));
        assert_ne!(a, Augmentation::from_seed(43, &config));
        assert!((0.9..1.1).contains(&a.scale));
        let (p, q) = ([1.0, 2.0, 0.5], [-0.5, 0.25, 1.5]);
        let d = |u: [f32; 3], v: [f32; 3]| {
            ((u[0] - v[0]).powi(2) + (u[1] - v[1]).powi(2) + (u[2] - v[2]).powi(2)).sqrt()
        };
        let ratio = d(a.apply(p), a.apply(q)) / d(p, q);
        assert!((ratio - a.scale).abs() < 1e-5);
        assert_eq!(a.apply(p)[2], p[2] * a.scale, "z is only scaled");
        let off = AugmentConfig {
            enabled: false,
            ..config
        };
        assert_eq!(Augmentation::from_seed(42, &off), Augmentation::identity());
    }
}
