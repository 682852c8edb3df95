//! AdamW with its state in the open, so that a checkpoint holds it and a resumed run continues
//! exactly where the killed one stood. `tch::nn::AdamW` keeps its moments inside libtorch with
//! no way to read or restore them: a run resumed with it starts a fresh optimiser, and its
//! updates differ from the uninterrupted run's from the first step on.
//!
//! One step, per parameter `p` with a gradient `g` (Loshchilov & Hutter's decoupled weight
//! decay, as `torch.optim.AdamW`), after scaling every gradient by `c = max / (‖g‖ + 1e-6)`
//! when the global norm `‖g‖` exceeds the clip limit:
//! `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `p ← p·(1 − lr·wd) − lr·(m/(1−β₁ᵗ)) /
//! (√(v/(1−β₂ᵗ)) + ε)`. Parameters without a gradient in a step are left alone.

use std::collections::HashMap;
use std::path::Path;

use tch::nn::VarStore;
use tch::{Kind, Tensor};

/// The hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamWParams {
    /// Learning rate.
    pub lr: f64,
    /// β₁.
    pub beta1: f64,
    /// β₂.
    pub beta2: f64,
    /// ε.
    pub eps: f64,
    /// Decoupled weight decay.
    pub weight_decay: f64,
}

impl Default for AdamWParams {
    /// `torch.optim.AdamW`'s defaults (lr 1e-3, β 0.9/0.999, ε 1e-8, weight decay 0.01).
    fn default() -> Self {
        AdamWParams {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
        }
    }
}

/// Why an optimiser state could not be saved or restored.
#[derive(Debug, thiserror::Error)]
pub enum OptimError {
    /// The state file lacks a tensor or holds one of another shape.
    #[error("optimiser state {path}: {message}")]
    State {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A libtorch error.
    #[error(transparent)]
    Torch(#[from] tch::TchError),
}

/// An optimiser of a var store's trainable variables, stepped on their gradients.
pub trait Optimiser {
    /// Zeroes every gradient.
    fn zero_grad(&self);
    /// One step on the current gradients, clipped to a global norm of `clip_norm` when
    /// given; returns the gradients' norm before clipping.
    fn step(&mut self, clip_norm: Option<f64>) -> f64;
}

/// The trainable variables of `vars`, sorted by name.
fn trainable(vars: &VarStore) -> (Vec<String>, Vec<Tensor>) {
    let named = vars.variables();
    let mut names: Vec<String> = named
        .iter()
        .filter(|(_, t)| t.requires_grad())
        .map(|(n, _)| n.clone())
        .collect();
    names.sort();
    let tensors = names.iter().map(|n| named[n].shallow_clone()).collect();
    (names, tensors)
}

/// What one step applies: the defined gradients of `vars`, their global norm, and the factor
/// that clips it to `clip_norm`.
struct Gradients {
    grads: Vec<Option<Tensor>>,
    norm: f64,
    clip: f64,
}

impl Gradients {
    fn of(vars: &[Tensor], clip_norm: Option<f64>) -> Self {
        let grads: Vec<Option<Tensor>> = vars
            .iter()
            .map(|p| Some(p.grad()).filter(Tensor::defined))
            .collect();
        let norm = tch::no_grad(|| {
            let squares: Vec<Tensor> = grads
                .iter()
                .flatten()
                .map(|g| g.square().sum(Kind::Float))
                .collect();
            if squares.is_empty() {
                return 0.0;
            }
            let total = squares
                .iter()
                .skip(1)
                .fold(squares[0].shallow_clone(), |a, b| a + b);
            f64::try_from(total.sqrt()).unwrap_or(f64::NAN)
        });
        let clip = match clip_norm {
            Some(max) if norm > max => max / (norm + 1e-6),
            _ => 1.0,
        };
        Gradients { grads, norm, clip }
    }
}

fn zero_gradients(vars: &[Tensor]) {
    for p in vars {
        let mut g = p.grad();
        if g.defined() {
            let _ = g.zero_();
        }
    }
}

/// Plain gradient descent, `p ← p − lr·g` (no momentum, no state): for updates that must
/// stop where the gradient vanishes.
#[derive(Debug)]
pub struct Sgd {
    lr: f64,
    vars: Vec<Tensor>,
}

impl Sgd {
    /// Gradient descent with learning rate `lr` over every trainable variable of `vars`.
    pub fn new(vars: &VarStore, lr: f64) -> Self {
        Sgd {
            lr,
            vars: trainable(vars).1,
        }
    }
}

impl Optimiser for Sgd {
    fn zero_grad(&self) {
        zero_gradients(&self.vars);
    }

    fn step(&mut self, clip_norm: Option<f64>) -> f64 {
        let g = Gradients::of(&self.vars, clip_norm);
        tch::no_grad(|| {
            for (p, grad) in self.vars.iter().zip(&g.grads) {
                if let Some(grad) = grad {
                    let _ = p.shallow_clone().g_sub_(&(grad * (g.clip * self.lr)));
                }
            }
        });
        g.norm
    }
}

/// AdamW over the trainable variables of a var store (sorted by name), with gradient-norm
/// clipping.
#[derive(Debug)]
pub struct AdamW {
    params: AdamWParams,
    names: Vec<String>,
    vars: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Steps taken.
    step: u64,
}

impl AdamW {
    /// A fresh optimiser (zero moments) over every trainable variable of `vars`.
    pub fn new(vars: &VarStore, params: AdamWParams) -> Self {
        let (names, vars) = trainable(vars);
        let zeros = || vars.iter().map(Tensor::zeros_like).collect();
        AdamW {
            params,
            names,
            m: zeros(),
            v: zeros(),
            vars,
            step: 0,
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The moments (`m.NAME`, `v.NAME`) and the step count (`step`) as named tensors.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut named = Vec::with_capacity(2 * self.names.len() + 1);
        for (i, n) in self.names.iter().enumerate() {
            named.push((format!("m.{n}"), self.m[i].shallow_clone()));
            named.push((format!("v.{n}"), self.v[i].shallow_clone()));
        }
        named.push(("step".into(), Tensor::from_slice(&[self.step as i64])));
        named
    }

    /// Writes [`AdamW::state`] to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<(), OptimError> {
        Ok(Tensor::write_safetensors(&self.state(), path)?)
    }

    /// Restores a state written by [`AdamW::save`] for the same variables.
    pub fn load(&mut self, path: &Path) -> Result<(), OptimError> {
        let bad = |message: String| OptimError::State {
            path: path.to_path_buf(),
            message,
        };
        let state: HashMap<String, Tensor> = Tensor::read_safetensors(path)
            .map_err(|e| bad(e.to_string()))?
            .into_iter()
            .collect();
        let get = |k: &str, like: &Tensor| -> Result<Tensor, OptimError> {
            let t = state
                .get(k)
                .ok_or_else(|| bad(format!("tensor {k} missing")))?;
            if t.size() != like.size() {
                return Err(bad(format!(
                    "tensor {k} has shape {:?}, expected {:?}",
                    t.size(),
                    like.size()
                )));
            }
            Ok(t.to_device(like.device()).to_kind(like.kind()))
        };
        let mut m = Vec::with_capacity(self.names.len());
        let mut v = Vec::with_capacity(self.names.len());
        for (i, n) in self.names.iter().enumerate() {
            m.push(get(&format!("m.{n}"), &self.vars[i])?);
            v.push(get(&format!("v.{n}"), &self.vars[i])?);
        }
        let step = state
            .get("step")
            .ok_or_else(|| bad("tensor step missing".into()))?
            .int64_value(&[0]);
        self.m = m;
        self.v = v;
        self.step = step.max(0) as u64;
        Ok(())
    }
}

impl Optimiser for AdamW {
    fn zero_grad(&self) {
        zero_gradients(&self.vars);
    }

    fn step(&mut self, clip_norm: Option<f64>) -> f64 {
        let gradients = Gradients::of(&self.vars, clip_norm);
        self.step += 1;
        let AdamWParams {
            lr,
            beta1: b1,
            beta2: b2,
            eps,
            weight_decay,
        } = self.params;
        let t = self.step.min(i32::MAX as u64) as i32;
        let (c1, c2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
        tch::no_grad(|| {
            for (i, grad) in gradients.grads.iter().enumerate() {
                let Some(grad) = grad else { continue };
                let g = grad * gradients.clip;
                let m = &mut self.m[i];
                let v = &mut self.v[i];
                let _ = m.g_mul_scalar_(b1).g_add_(&(&g * (1.0 - b1)));
                let _ = v.g_mul_scalar_(b2).g_add_(&(g.square() * (1.0 - b2)));
                let update = (&*m / c1) / ((&*v / c2).sqrt() + eps);
                let mut p = self.vars[i].shallow_clone();
                if weight_decay > 0.0 {
                    let _ = p.g_mul_scalar_(1.0 - lr * weight_decay);
                }
                let _ = p.g_sub_(&(update * lr));
            }
        });
        gradients.norm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;
    use tch::nn::Module;

    fn net(vars: &VarStore) -> tch::nn::Linear {
        tch::nn::linear(vars.root() / "l", 3, 2, Default::default())
    }

    fn train(opt: &mut AdamW, layer: &tch::nn::Linear, steps: usize) {
        let x = Tensor::from_slice(&[0.5f32, -1.0, 2.0, 1.5, 0.25, -0.75]).view([2, 3]);
        for _ in 0..steps {
            opt.zero_grad();
            layer.forward(&x).square().sum(Kind::Float).backward();
            opt.step(Some(0.5));
        }
    }

    #[test]
    fn a_restored_state_continues_exactly() {
        tch::manual_seed(1);
        let a = VarStore::new(Device::Cpu);
        let la = net(&a);
        let mut b = VarStore::new(Device::Cpu);
        let lb = net(&b);
        b.copy(&a).unwrap();
        let params = AdamWParams {
            lr: 0.05,
            ..Default::default()
        };
        let mut oa = AdamW::new(&a, params);
        train(&mut oa, &la, 6);

        let mut ob = AdamW::new(&b, params);
        train(&mut ob, &lb, 3);
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("opt.safetensors");
        ob.save(&file).unwrap();
        // A fresh optimiser from the same weights: what a resume without the state did.
        let mut c = VarStore::new(Device::Cpu);
        let lc = net(&c);
        c.copy(&b).unwrap();
        train(&mut AdamW::new(&c, params), &lc, 3);

        let mut resumed = AdamW::new(&b, params);
        resumed.load(&file).unwrap();
        assert_eq!(resumed.steps(), 3);
        train(&mut resumed, &lb, 3);
        let (va, vb, vc) = (a.variables(), b.variables(), c.variables());
        for (name, t) in &va {
            assert!(t.equal(&vb[name]), "{name} differs after the resume");
        }
        assert!(
            va.iter().any(|(name, t)| !t.equal(&vc[name])),
            "a fresh optimiser continued the same way"
        );
    }

    #[test]
    fn a_state_of_other_variables_is_refused() {
        let a = VarStore::new(Device::Cpu);
        let _ = net(&a);
        let opt = AdamW::new(&a, AdamWParams::default());
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("opt.safetensors");
        opt.save(&file).unwrap();
        let b = VarStore::new(Device::Cpu);
        let _ = tch::nn::linear(b.root() / "l", 4, 2, Default::default());
        let err = AdamW::new(&b, AdamWParams::default())
            .load(&file)
            .unwrap_err()
            .to_string();
        assert!(err.contains("shape"), "{err}");
    }
}
