//! Training-time augmentation of a sample (REFERENCE §3.5, CFD): random rotation (z fully,
//! x and y slightly), bounding-box normalisation to the unit cube, Gaussian jitter, elastic
//! distortion, clipping; targets `p − centre` with the centre transformed but not distorted.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal};
use serde::{Deserialize, Serialize};

/// Augmentation parameters; defaults are the reference's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentParams {
    /// Largest |rotation| about x and y, radians (π/18).
    pub tilt: f32,
    /// Added to the scale in the bounding-box normalisation (1e-5).
    pub scale_eps: f32,
    /// Jitter σ in normalised units (0.005).
    pub jitter: f32,
    /// Probability of elastic distortion (0.8).
    pub elastic_probability: f64,
    /// Elastic (granularity, magnitude) passes in normalised units ((0.2, 0.4), (0.4, 0.8)).
    pub elastic: Vec<(f32, f32)>,
}

impl Default for AugmentParams {
    fn default() -> Self {
        AugmentParams {
            tilt: std::f32::consts::PI / 18.0,
            scale_eps: 1e-5,
            jitter: 0.005,
            elastic_probability: 0.8,
            elastic: vec![(0.2, 0.4), (0.4, 0.8)],
        }
    }
}

type Mat = [[f32; 3]; 3];

fn mul(a: &Mat, b: &Mat) -> Mat {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn apply(m: &Mat, p: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2])
}

fn rotation(rng: &mut ChaCha8Rng, tilt: f32) -> Mat {
    let (z, x, y) = (
        rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
        rng.random_range(-tilt..=tilt),
        rng.random_range(-tilt..=tilt),
    );
    let rz = [
        [z.cos(), -z.sin(), 0.0],
        [z.sin(), z.cos(), 0.0],
        [0.0, 0.0, 1.0],
    ];
    let rx = [
        [1.0, 0.0, 0.0],
        [0.0, x.cos(), -x.sin()],
        [0.0, x.sin(), x.cos()],
    ];
    let ry = [
        [y.cos(), 0.0, y.sin()],
        [0.0, 1.0, 0.0],
        [-y.sin(), 0.0, y.cos()],
    ];
    mul(&rz, &mul(&rx, &ry))
}

/// Elastic distortion as in PointGroup/Mask3D: a Gaussian noise grid of cell `gran`, blurred
/// twice by 3-tap box filters along each axis, trilinearly interpolated, times `mag`.
fn elastic(points: &mut [[f32; 3]], gran: f32, mag: f32, rng: &mut ChaCha8Rng) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points.iter() {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let dims: [usize; 3] = std::array::from_fn(|a| ((hi[a] - lo[a]) / gran) as usize + 3);
    let idx = |i: usize, j: usize, k: usize| (i * dims[1] + j) * dims[2] + k;
    let mut noise: Vec<[f32; 3]> = (0..dims[0] * dims[1] * dims[2])
        .map(|_| std::array::from_fn(|_| StandardNormal.sample(rng)))
        .collect();
    for _ in 0..2 {
        for axis in 0..3 {
            let prev = noise.clone();
            for i in 0..dims[0] {
                for j in 0..dims[1] {
                    for k in 0..dims[2] {
                        let mut acc = [0f32; 3];
                        for d in [-1i64, 0, 1] {
                            let mut c = [i as i64, j as i64, k as i64];
                            c[axis] += d;
                            // Zero padding outside the grid (scipy's `constant` mode).
                            if c[axis] < 0 || c[axis] >= dims[axis] as i64 {
                                continue;
                            }
                            let v = prev[idx(c[0] as usize, c[1] as usize, c[2] as usize)];
                            for a in 0..3 {
                                acc[a] += v[a] / 3.0;
                            }
                        }
                        noise[idx(i, j, k)] = acc;
                    }
                }
            }
        }
    }
    for p in points.iter_mut() {
        // Grid node n sits at lo + gran·(n − 1).
        let f: [f32; 3] = std::array::from_fn(|a| (p[a] - lo[a]) / gran + 1.0);
        let i0: [usize; 3] = std::array::from_fn(|a| (f[a].floor() as usize).min(dims[a] - 2));
        let t: [f32; 3] = std::array::from_fn(|a| (f[a] - i0[a] as f32).clamp(0.0, 1.0));
        let mut d = [0f32; 3];
        for corner in 0..8 {
            let o = [(corner >> 2) & 1, (corner >> 1) & 1, corner & 1];
            let w: f32 = (0..3)
                .map(|a| if o[a] == 1 { t[a] } else { 1.0 - t[a] })
                .product();
            let v = noise[idx(i0[0] + o[0], i0[1] + o[1], i0[2] + o[2])];
            for a in 0..3 {
                d[a] += w * v[a];
            }
        }
        for a in 0..3 {
            p[a] += d[a] * mag;
        }
    }
}

/// Augments `points` (metric) with their objects' centres (`labels[i] = k + 1` for
/// `centres[k]`, 0 = background): returns normalised points and their targets.
pub fn augment(
    points: &[[f32; 3]],
    labels: &[u32],
    centres: &[[f32; 3]],
    params: &AugmentParams,
    rng: &mut ChaCha8Rng,
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let r = rotation(rng, params.tilt);
    let mut pts: Vec<[f32; 3]> = points.iter().map(|&p| apply(&r, p)).collect();
    let mut cs: Vec<[f32; 3]> = centres.iter().map(|&c| apply(&r, c)).collect();
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in &pts {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let mid: [f32; 3] = std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]));
    let scale = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f32, f32::max) + params.scale_eps;
    let norm = |p: [f32; 3]| -> [f32; 3] { std::array::from_fn(|a| (p[a] - mid[a]) / scale) };
    pts.iter_mut().for_each(|p| *p = norm(*p));
    cs.iter_mut().for_each(|c| *c = norm(*c));
    let jitter = Normal::new(0.0, params.jitter.max(0.0)).expect("σ ≥ 0");
    for p in pts.iter_mut() {
        for v in p.iter_mut() {
            *v += jitter.sample(rng);
        }
    }
    if rng.random_bool(params.elastic_probability) {
        for &(g, m) in &params.elastic {
            elastic(&mut pts, g, m, rng);
        }
    }
    for p in pts.iter_mut() {
        for v in p.iter_mut() {
            *v = v.clamp(-0.5, 0.5);
        }
    }
    let targets = pts
        .iter()
        .zip(labels)
        .map(|(p, &l)| match l {
            0 => [0.0; 3],
            k => {
                let c = cs[k as usize - 1];
                [p[0] - c[0], p[1] - c[1], p[2] - c[2]]
            }
        })
        .collect();
    (pts, targets)
}
