//! Training of the centre field (REFERENCE §3.5, CFT): batches of augmented samples, the
//! per-point Euclidean loss averaged over foreground and over background, AdamW with
//! gradient-norm clipping ([`crate::optim::AdamW`], whose moments are checkpointed so that a
//! resumed run continues exactly).

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use super::augment::{AugmentParams, augment};
use super::verify::cell;
use super::{CenterField, CenterFieldError, Result};
use crate::optim::{AdamW, AdamWParams, Optimiser};

/// Optimisation settings; defaults are the reference's except the batch size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainParams {
    /// AdamW learning rate (1e-4).
    pub lr: f64,
    /// AdamW weight decay (0).
    pub weight_decay: f64,
    /// AdamW β₁ (0.9).
    pub beta1: f64,
    /// AdamW β₂ (0.999).
    pub beta2: f64,
    /// AdamW ε (1e-8).
    pub eps: f64,
    /// Gradient-norm clip (1.0).
    pub clip_norm: f64,
    /// Samples per step (40 in the reference; smaller on CPUs).
    pub batch_size: usize,
    /// Query points per sample per step (a random subset; the occupancy uses all points).
    pub max_points: usize,
    /// Augmentation.
    pub augment: AugmentParams,
    /// Decay of the exponential moving average of the weights, updated after every step
    /// (0.9999 in the reference); 0 keeps no average.
    pub ema_decay: f64,
}

impl Default for TrainParams {
    fn default() -> Self {
        TrainParams {
            lr: 1e-4,
            weight_decay: 0.0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            clip_norm: 1.0,
            batch_size: 40,
            max_points: 2048,
            augment: AugmentParams::default(),
            ema_decay: 0.9999,
        }
    }
}

/// One training sample: metric points, per-point object (`k + 1` → `centres[k]`, 0 = background).
#[derive(Debug, Clone)]
pub struct TrainSample {
    /// Points.
    pub points: Vec<[f32; 3]>,
    /// Object of every point.
    pub labels: Vec<u32>,
    /// Object centres.
    pub centres: Vec<[f32; 3]>,
}

/// Losses of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepMetrics {
    /// Mean foreground + mean background error.
    pub loss: f64,
    /// Mean Euclidean error over foreground points.
    pub fg: f64,
    /// Mean Euclidean error over background points.
    pub bg: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
}

/// A batch ready for the network.
#[derive(Debug)]
pub struct Batch {
    /// `[B, 1, G, G, G]`.
    pub occupancy: Tensor,
    /// `[B, N, 3]` (zero-padded).
    pub queries: Tensor,
    /// `[B, N, 3]`.
    pub targets: Tensor,
    /// `[B, N]`: 1 foreground, 0 otherwise.
    pub fg: Tensor,
    /// `[B, N]`: 1 background, 0 otherwise (padding is neither).
    pub bg: Tensor,
}

/// Augments `samples` and builds the batch on `device`.
pub fn make_batch(
    samples: &[TrainSample],
    grid: i64,
    params: &TrainParams,
    rng: &mut ChaCha8Rng,
    device: Device,
) -> Batch {
    let g = grid as usize;
    let b = samples.len();
    let mut per = Vec::with_capacity(b);
    for s in samples {
        let (pts, tgt) = augment(&s.points, &s.labels, &s.centres, &params.augment, rng);
        let mut occ = vec![0f32; g * g * g];
        for p in &pts {
            let [x, y, z] = cell(*p, grid).map(|v| v as usize);
            occ[(x * g + y) * g + z] = 1.0;
        }
        let n = pts.len();
        let mut pick: Vec<usize> = (0..n).collect();
        if n > params.max_points {
            for i in 0..params.max_points {
                let j = rng.random_range(i..n);
                pick.swap(i, j);
            }
            pick.truncate(params.max_points);
        }
        per.push((occ, pts, tgt, pick, s));
    }
    let n_max = per.iter().map(|p| p.3.len()).max().unwrap_or(0);
    let mut occ_all = Vec::with_capacity(b * g * g * g);
    let mut q = vec![0f32; b * n_max * 3];
    let mut t = vec![0f32; b * n_max * 3];
    let mut fg = vec![0f32; b * n_max];
    let mut bg = vec![0f32; b * n_max];
    for (i, (occ, pts, tgt, pick, s)) in per.iter().enumerate() {
        occ_all.extend_from_slice(occ);
        for (j, &k) in pick.iter().enumerate() {
            let o = i * n_max + j;
            q[o * 3..o * 3 + 3].copy_from_slice(&pts[k]);
            t[o * 3..o * 3 + 3].copy_from_slice(&tgt[k]);
            if s.labels[k] > 0 {
                fg[o] = 1.0;
            } else {
                bg[o] = 1.0;
            }
        }
    }
    let (bi, ni) = (b as i64, n_max as i64);
    Batch {
        occupancy: Tensor::from_slice(&occ_all)
            .view([bi, 1, grid, grid, grid])
            .to_device(device),
        queries: Tensor::from_slice(&q).view([bi, ni, 3]).to_device(device),
        targets: Tensor::from_slice(&t).view([bi, ni, 3]).to_device(device),
        fg: Tensor::from_slice(&fg).view([bi, ni]).to_device(device),
        bg: Tensor::from_slice(&bg).view([bi, ni]).to_device(device),
    }
}

/// `(loss, fg, bg)`: mean Euclidean error over foreground + over background points.
pub fn field_loss(pred: &Tensor, batch: &Batch) -> (Tensor, Tensor, Tensor) {
    let err = (pred - &batch.targets)
        .square()
        .sum_dim_intlist([-1i64].as_slice(), false, Kind::Float)
        .clamp_min(1e-12)
        .sqrt();
    let mean = |m: &Tensor| (&err * m).sum(Kind::Float) / m.sum(Kind::Float).clamp_min(1.0);
    let fg = mean(&batch.fg);
    let bg = mean(&batch.bg);
    (&fg + &bg, fg, bg)
}

/// The network with its AdamW state.
#[derive(Debug)]
pub struct Trainer {
    /// The network being trained.
    pub net: CenterField,
    /// Settings.
    pub params: TrainParams,
    opt: AdamW,
    /// The moving average of the weights (when `params.ema_decay > 0`), saved beside the
    /// checkpoint as a checkpoint of its own ([`ema_path`]).
    pub ema: Option<CenterField>,
}

impl Trainer {
    /// A fresh optimiser for `net`; the moving average starts at `net`'s weights.
    pub fn new(net: CenterField, params: TrainParams) -> Result<Self> {
        let opt = AdamW::new(
            net.var_store(),
            AdamWParams {
                lr: params.lr,
                beta1: params.beta1,
                beta2: params.beta2,
                eps: params.eps,
                weight_decay: params.weight_decay,
            },
        );
        let ema = if params.ema_decay > 0.0 {
            Some(net.duplicate()?)
        } else {
            None
        };
        Ok(Trainer {
            net,
            params,
            opt,
            ema,
        })
    }

    /// Optimiser steps taken.
    pub fn step(&self) -> u64 {
        self.opt.steps()
    }

    /// `ema ← d·ema + (1 − d)·weights`.
    fn update_average(&self) {
        let Some(ema) = &self.ema else { return };
        let d = self.params.ema_decay;
        let weights = self.net.var_store().variables();
        tch::no_grad(|| {
            for (name, mut avg) in ema.var_store().variables() {
                let _ = avg.g_mul_scalar_(d).g_add_(&(&weights[&name] * (1.0 - d)));
            }
        });
    }

    /// One optimiser step on `samples`.
    pub fn train_step(&mut self, samples: &[TrainSample], rng: &mut ChaCha8Rng) -> StepMetrics {
        let batch = make_batch(
            samples,
            self.net.config().grid,
            &self.params,
            rng,
            self.net.device(),
        );
        self.opt.zero_grad();
        let pred = self.net.forward(&batch.occupancy, &batch.queries);
        let (loss, fg, bg) = field_loss(&pred, &batch);
        loss.backward();
        let grad_norm = self.opt.step(Some(self.params.clip_norm));
        self.update_average();
        let f = |t: &Tensor| f64::try_from(t).unwrap_or(f64::NAN);
        StepMetrics {
            loss: f(&loss),
            fg: f(&fg),
            bg: f(&bg),
            grad_norm,
        }
    }

    /// Writes the network to `path`, the optimiser state to `path` with extension
    /// `opt.safetensors` (moments and the step count) and the moving average to [`ema_path`].
    pub fn save(&self, path: &Path) -> Result<()> {
        self.net.save(path)?;
        if let Some(ema) = &self.ema {
            ema.save(&ema_path(path))?;
        }
        self.opt
            .save(&optimiser_path(path))
            .map_err(|e| CenterFieldError::Checkpoint {
                path: optimiser_path(path),
                message: e.to_string(),
            })
    }

    /// Restores a run saved by [`Trainer::save`]. A run saved without a moving average starts
    /// one at the saved weights when `params.ema_decay > 0`.
    pub fn resume(path: &Path, params: TrainParams, device: Device) -> Result<Self> {
        let net = CenterField::load(path, device)?;
        let mut tr = Trainer::new(net, params)?;
        let average = ema_path(path);
        if tr.ema.is_some() && average.exists() {
            tr.ema = Some(CenterField::load(&average, device)?);
        }
        let opt = optimiser_path(path);
        tr.opt
            .load(&opt)
            .map_err(|e| CenterFieldError::Checkpoint {
                path: opt.clone(),
                message: e.to_string(),
            })?;
        Ok(tr)
    }
}

/// Where [`Trainer::save`] puts the moving average of the weights for a checkpoint at `path`
/// (a checkpoint that [`CenterField::load`] reads).
pub fn ema_path(path: &Path) -> std::path::PathBuf {
    path.with_extension("ema.safetensors")
}

/// Where [`Trainer::save`] puts the optimiser state for a checkpoint at `path`.
pub fn optimiser_path(path: &Path) -> std::path::PathBuf {
    path.with_extension("opt.safetensors")
}

/// The samples of a `foundobj synth objects` folder, grouped by scene folder: a step draws a
/// random scene, then a random sample file of it (REFERENCE §3.5), so that scenes with many
/// samples are not drawn more often.
#[derive(Debug, Clone)]
pub struct SampleSet {
    scenes: Vec<Vec<std::path::PathBuf>>,
}

impl SampleSet {
    /// The samples under `dir`; an error when there are none.
    pub fn open(dir: &Path) -> Result<Self> {
        let files = foundobj_core::synth::objects::list_samples(dir).map_err(|e| {
            CenterFieldError::Samples(format!("listing samples in {}: {e}", dir.display()))
        })?;
        if files.is_empty() {
            return Err(CenterFieldError::Samples(format!(
                "no samples under {} (run `foundobj synth objects`)",
                dir.display()
            )));
        }
        let mut scenes: Vec<Vec<std::path::PathBuf>> = Vec::new();
        for f in files {
            match scenes.last_mut() {
                Some(last) if last[0].parent() == f.parent() => last.push(f),
                _ => scenes.push(vec![f]),
            }
        }
        Ok(SampleSet { scenes })
    }

    /// Sample files.
    pub fn len(&self) -> usize {
        self.scenes.iter().map(Vec::len).sum()
    }

    /// Whether there are none (never, for an opened set).
    pub fn is_empty(&self) -> bool {
        self.scenes.is_empty()
    }

    /// Scene folders.
    pub fn num_scenes(&self) -> usize {
        self.scenes.len()
    }

    /// The batch of the step after `step` in a run seeded `seed`, and the generator that
    /// step goes on with (augmentation): every step draws from `seed ⊕ (step + 1)·φ`, so a
    /// resumed run draws what the uninterrupted one would have.
    pub fn batch(
        &self,
        seed: u64,
        step: u64,
        size: usize,
    ) -> Result<(Vec<TrainSample>, ChaCha8Rng)> {
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ (step + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut batch = Vec::with_capacity(size);
        for _ in 0..size {
            let scene = &self.scenes[rng.random_range(0..self.scenes.len())];
            let file = &scene[rng.random_range(0..scene.len())];
            let s = foundobj_core::synth::objects::read_sample(file).map_err(|e| {
                CenterFieldError::Samples(format!("reading {}: {e}", file.display()))
            })?;
            batch.push(TrainSample {
                points: s.points,
                labels: s.labels,
                centres: s.centres,
            });
        }
        Ok((batch, rng))
    }
}
