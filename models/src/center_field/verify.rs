//! Geometric verification of candidates with the network (REFERENCE §3.1, §3.4): bounding-box
//! centring and isotropic scaling to longest side 1, occupancy grid, batched forward; the verdict
//! on the predicted field (gate, shift, DBSCAN, one cluster) is `foundobj_core::field_verdict`.

use tch::{Kind, Tensor};

use foundobj_core::field_verdict::GeometricVerifier;
pub use foundobj_core::field_verdict::{
    Verification, VerifyParams, frame, normalise, verdict, verify_known_field,
};

use super::{CenterField, CenterFieldError, Result};

/// The occupancy cell of a normalised point: `floor((p + 0.5)·grid)` clamped to `[0, grid)`.
pub fn cell(p: [f32; 3], grid: i64) -> [i64; 3] {
    p.map(|v| (((v + 0.5) * grid as f32).floor() as i64).clamp(0, grid - 1))
}

/// Occupancy grids `[B, 1, G, G, G]` (float 0/1) of a batch of normalised point sets.
pub fn occupancy(sets: &[&[[f32; 3]]], grid: i64) -> Tensor {
    let g = grid as usize;
    let mut occ = vec![0f32; sets.len() * g * g * g];
    for (i, set) in sets.iter().enumerate() {
        for p in set.iter() {
            let [x, y, z] = cell(*p, grid).map(|v| v as usize);
            occ[((i * g + x) * g + y) * g + z] = 1.0;
        }
    }
    Tensor::from_slice(&occ).view([sets.len() as i64, 1, grid, grid, grid])
}

impl CenterField {
    /// The predicted field at every point of each normalised point set. The encoder and the
    /// self-attention blocks run batched; each set's queries then attend to its own tokens
    /// without padding.
    pub fn predict(&self, sets: &[&[[f32; 3]]]) -> Vec<Vec<[f32; 3]>> {
        if sets.is_empty() {
            return Vec::new();
        }
        // libtorch's CPU convolution takes another path (unfold and GEMM, not oneDNN) for a
        // batch of one small grid, which rounds differently: a lone sample is encoded as a
        // pair, so that its field is bit for bit what it would be in any batch.
        let pair;
        let encoded: &[&[[f32; 3]]] = if sets.len() == 1 && self.device() == tch::Device::Cpu {
            pair = [sets[0], sets[0]];
            &pair
        } else {
            sets
        };
        let occ = occupancy(encoded, self.config.grid);
        let device = self.device();
        tch::no_grad(|| {
            let (k, v) = self
                .decoder
                .keys_values(&self.encode(&occ.to_device(device)));
            let projection = self.decoder.query_projection();
            sets.iter()
                .enumerate()
                .map(|(i, set)| {
                    let flat: Vec<f32> = set.iter().flatten().copied().collect();
                    let q = Tensor::from_slice(&flat)
                        .view([1, set.len() as i64, 3])
                        .to_device(device);
                    let i = i as i64;
                    let out = self
                        .decoder
                        .query_with(&projection, &k.narrow(0, i, 1), &v.narrow(0, i, 1), &q)
                        .to_kind(Kind::Float)
                        .to_device(tch::Device::Cpu)
                        .contiguous()
                        .view([-1]);
                    let values: Vec<f32> = Vec::try_from(&out).expect("field is a float tensor");
                    values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
                })
                .collect()
        })
    }

    /// Verifies candidates (metric point sets) with the default [`VerifyParams`].
    pub fn verify_batch(&self, candidates: &[&[[f32; 3]]]) -> Result<Vec<Verification>> {
        self.verify_batch_with(candidates, &VerifyParams::default())
    }

    /// Verifies candidates with explicit thresholds. Candidates are normalised, grouped by
    /// size into forward batches of `params.batch_size`, and judged independently; the result
    /// is in input order. Errors: a candidate without points or with a non-finite coordinate.
    pub fn verify_batch_with(
        &self,
        candidates: &[&[[f32; 3]]],
        params: &VerifyParams,
    ) -> Result<Vec<Verification>> {
        let mut normalised: Vec<Option<Vec<[f32; 3]>>> = Vec::with_capacity(candidates.len());
        for (index, c) in candidates.iter().enumerate() {
            if c.is_empty() {
                return Err(CenterFieldError::Candidate {
                    index,
                    problem: "no points".into(),
                });
            }
            if let Some(j) = c.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
                return Err(CenterFieldError::Candidate {
                    index,
                    problem: format!("point {j} has a non-finite coordinate {:?}", c[j]),
                });
            }
            normalised.push(normalise(c));
        }
        let mut out = vec![None; candidates.len()];
        let mut order: Vec<usize> = (0..candidates.len()).collect();
        order.sort_by_key(|&i| candidates[i].len());
        for (i, n) in normalised.iter().enumerate() {
            if n.is_none() {
                out[i] = Some(Verification::failed(candidates[i].len()));
            }
        }
        let live: Vec<usize> = order
            .into_iter()
            .filter(|&i| normalised[i].is_some())
            .collect();
        for chunk in live.chunks(params.batch_size.max(1)) {
            let sets: Vec<&[[f32; 3]]> = chunk
                .iter()
                .map(|&i| {
                    normalised[i]
                        .as_deref()
                        .expect("live candidates are normalised")
                })
                .collect();
            let fields = self.predict(&sets);
            for ((&i, set), field) in chunk.iter().zip(&sets).zip(&fields) {
                out[i] = Some(verdict(set, field, params)?);
            }
        }
        Ok(out
            .into_iter()
            .map(|v| v.expect("every candidate judged"))
            .collect())
    }
}

impl GeometricVerifier for CenterField {
    fn verify_sets(
        &self,
        sets: &[&[[f32; 3]]],
        params: &VerifyParams,
    ) -> std::result::Result<Vec<Verification>, Box<dyn std::error::Error + Send + Sync>> {
        Ok(self.verify_batch_with(sets, params)?)
    }
}
