//! NCut initial masks (REFERENCE §5): iterative spectral bipartition of a scene's possible
//! superpoints on their semantic features, the UnScene3D-style baseline and FoundObj's
//! "pre-pseudo" masks.
//!
//! Per iteration (at most `max_iterations`): the cosine matrix of the L2-normalised features
//! (painted superpoints' features zeroed), min-max normalised per row, shifted by the global
//! minimum of its non-zero entries, clamped and scaled by the global maximum; restricted to the
//! 0.05 m adjacency (diagonal included) and binarised at `tau`; zeros become `eps`; painted rows
//! and columns become `eps`. The matrix is not symmetric (row normalisation): like the
//! reference's `eigh(UPLO='L')`, only its lower triangle is used. The Fiedler vector of
//! `D^-½ (D − A) D^-½` (D = column sums), scaled by `D^-½`, is split at its mean; a side covering
//! more than `max_foreground_fraction` of the voxels is flipped. Fewer than `min_superpoints`
//! new superpoints are painted silently; otherwise they are emitted with λ₂ and painted.
//! Emitted masks are split into connected components of the adjacency and filtered by size
//! and extent.
//!
//! The matrix is `eps` everywhere but on adjacency entries, so the operator is applied as
//! `eps·J + (1 − eps)·B` with a sparse binary `B`: Lanczos (full reorthogonalisation) finds the
//! two smallest eigenpairs in O(iterations × edges); small problems use a dense solver.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::mesh::bounding_box;
use crate::scene::Scene;
use crate::superpoint_stats::{PossibleFilter, SuperpointStats};
use crate::{Error, Result};

/// NCut parameters; defaults are the reference constants (REFERENCE §5, §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NcutConfig {
    /// Binarisation threshold of the normalised affinity (0.8).
    pub tau: f64,
    /// Value that replaces zero affinities (1e-5).
    pub eps: f64,
    /// Bipartitions per scene (20).
    pub max_iterations: usize,
    /// A foreground covering more than this fraction of the voxels is flipped (0.6).
    pub max_foreground_fraction: f64,
    /// Bipartitions with fewer new superpoints are painted without emitting a mask (4).
    pub min_superpoints: usize,
    /// Which superpoints take part (0.3 / 1.8 m, 300 / 10 voxels).
    pub filter: PossibleFilter,
    /// Voxel edge for sizes and extents, metres (0.02).
    pub voxel: f32,
    /// Fewest voxels of a kept mask (100).
    pub min_voxels: u32,
    /// Most voxels of a kept mask (8000).
    pub max_voxels: u32,
    /// A kept mask's larger horizontal extent is above this, metres (0.15).
    pub min_extent_xy: f32,
    /// … and below this, metres (4.0).
    pub max_extent_xy: f32,
    /// A kept mask's vertical extent is below this, metres (2.5).
    pub max_extent_z: f32,
}

impl Default for NcutConfig {
    fn default() -> Self {
        NcutConfig {
            tau: 0.8,
            eps: 1e-5,
            max_iterations: 20,
            max_foreground_fraction: 0.6,
            min_superpoints: 4,
            filter: PossibleFilter::ncut(),
            voxel: 0.02,
            min_voxels: 100,
            max_voxels: 8000,
            min_extent_xy: 0.15,
            max_extent_xy: 4.0,
            max_extent_z: 2.5,
        }
    }
}

/// One NCut mask.
#[derive(Debug, Clone, PartialEq)]
pub struct NcutMask {
    /// Superpoint ids of the scene, ascending.
    pub superpoints: Vec<u32>,
    /// λ₂ of the bipartition that produced it (the reference scores masks by −λ₂).
    pub eigenvalue: f64,
    /// Voxels of the mask.
    pub voxels: u32,
}

/// Runs NCut on `scene`; masks are returned in the order they were found.
pub fn ncut_masks(scene: &Scene, config: &NcutConfig) -> Result<Vec<NcutMask>> {
    let features = scene.sp_feature.as_ref().ok_or_else(|| {
        Error::invalid(format!(
            "scene {}: NCut needs semantic features and the scene has none",
            scene.name
        ))
    })?;
    let stats = SuperpointStats::compute(scene, config.voxel);
    let possible = stats.possible(&config.filter);
    let subset: Vec<u32> = (0..scene.num_superpoints() as u32)
        .filter(|&k| possible[k as usize])
        .collect();
    let n = subset.len();
    if n < 2 {
        return Ok(Vec::new());
    }
    let mut local = vec![u32::MAX; scene.num_superpoints()];
    for (i, &k) in subset.iter().enumerate() {
        local[k as usize] = i as u32;
    }
    // Adjacency among the subset, diagonal included, rows ascending.
    let conn: Vec<Vec<u32>> = subset
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let mut row: Vec<u32> = scene
                .adjacency
                .row(k as usize)
                .iter()
                .map(|&j| local[j as usize])
                .filter(|&j| j != u32::MAX)
                .collect();
            row.push(i as u32);
            row.sort_unstable();
            row.dedup();
            row
        })
        .collect();
    let cosine = cosine_matrix(features.dim, &subset, |k| features.row(k as usize));
    let weight: Vec<f64> = subset
        .iter()
        .map(|&k| stats.voxels[k as usize] as f64)
        .collect();
    let total_weight: f64 = weight.iter().sum();

    let mut painted = vec![false; n];
    let mut emitted: Vec<(Vec<u32>, f64)> = Vec::new();
    for _ in 0..config.max_iterations {
        if painted.iter().all(|&p| p) {
            break;
        }
        let b = binary_affinity(&cosine, n, &conn, &painted, config.tau);
        let Some((lambda, fiedler)) = fiedler(&b, n, config.eps) else {
            break;
        };
        let mean = fiedler.iter().sum::<f64>() / n as f64;
        let mut side: Vec<bool> = fiedler.iter().map(|&v| v > mean).collect();
        let covered: f64 = side
            .iter()
            .zip(&weight)
            .filter(|(s, _)| **s)
            .map(|(_, w)| w)
            .sum();
        if covered > config.max_foreground_fraction * total_weight {
            side.iter_mut().for_each(|s| *s = !*s);
        }
        let new: Vec<u32> = (0..n as u32)
            .filter(|&i| side[i as usize] && !painted[i as usize])
            .collect();
        if new.is_empty() {
            break;
        }
        for &i in &new {
            painted[i as usize] = true;
        }
        if new.len() >= config.min_superpoints {
            emitted.push((new, lambda));
        }
    }

    let members = representative_members(scene, &stats);
    let mut masks = Vec::new();
    for (set, lambda) in emitted {
        for component in components(&set, &conn) {
            let superpoints: Vec<u32> = {
                let mut s: Vec<u32> = component.iter().map(|&i| subset[i as usize]).collect();
                s.sort_unstable();
                s
            };
            let voxels: u32 = superpoints.iter().map(|&k| stats.voxels[k as usize]).sum();
            if voxels < config.min_voxels || voxels > config.max_voxels {
                continue;
            }
            let (lo, hi) = bounding_box(
                superpoints
                    .iter()
                    .flat_map(|&k| members[k as usize].iter())
                    .map(|&p| scene.xyz[p as usize]),
            );
            let xy = (hi[0] - lo[0]).max(hi[1] - lo[1]);
            if xy <= config.min_extent_xy
                || xy >= config.max_extent_xy
                || hi[2] - lo[2] >= config.max_extent_z
            {
                continue;
            }
            masks.push(NcutMask {
                superpoints,
                eigenvalue: lambda,
                voxels,
            });
        }
    }
    Ok(masks)
}

/// Dense cosine matrix (f32, row-major) of the L2-normalised feature rows of `subset`.
fn cosine_matrix<'a>(dim: usize, subset: &[u32], row: impl Fn(u32) -> &'a [f32]) -> Vec<f32> {
    let n = subset.len();
    let unit: Vec<Vec<f32>> = subset
        .iter()
        .map(|&k| {
            let r = row(k);
            let norm = r.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
            r.iter().map(|v| v / norm).collect()
        })
        .collect();
    let mut cos = vec![0f32; n * n];
    for i in 0..n {
        for j in i..n {
            let c = (0..dim)
                .map(|d| unit[i][d] * unit[j][d])
                .sum::<f32>()
                .clamp(-1.0, 1.0);
            cos[i * n + j] = c;
            cos[j * n + i] = c;
        }
    }
    cos
}

/// The sparse binary part `B` of the affinity: `(i, j)` with j adjacent to i, neither painted,
/// and normalised affinity above `tau`. Row i lists its j.
fn binary_affinity(
    cos: &[f32],
    n: usize,
    conn: &[Vec<u32>],
    painted: &[bool],
    tau: f64,
) -> Vec<Vec<u32>> {
    // Painted superpoints' features are zero: their cosine with anything is 0.
    let value = |i: usize, j: usize| {
        if painted[i] || painted[j] {
            0.0
        } else {
            cos[i * n + j] as f64
        }
    };
    let mut row_min = vec![0f64; n];
    let mut row_range = vec![0f64; n];
    for i in 0..n {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for j in 0..n {
            let v = value(i, j);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        row_min[i] = lo;
        row_range[i] = hi - lo;
    }
    let normalised = |i: usize, j: usize| {
        if row_range[i] > 0.0 {
            (value(i, j) - row_min[i]) / row_range[i]
        } else {
            0.0
        }
    };
    let mut global_min = f64::INFINITY;
    let mut global_max = 0f64;
    for i in 0..n {
        for j in 0..n {
            let v = normalised(i, j);
            if v != 0.0 {
                global_min = global_min.min(v);
            }
            global_max = global_max.max(v);
        }
    }
    if !global_min.is_finite() {
        return vec![Vec::new(); n];
    }
    let scale = (global_max - global_min).max(0.0) + 1e-5;
    conn.iter()
        .enumerate()
        .map(|(i, row)| {
            if painted[i] {
                return Vec::new();
            }
            row.iter()
                .copied()
                .filter(|&j| {
                    !painted[j as usize]
                        && ((normalised(i, j as usize) - global_min).max(0.0) / scale) > tau
                })
                .collect()
        })
        .collect()
}

/// λ₂ and the `D^-½`-scaled Fiedler vector of the normalised Laplacian of
/// `A = eps + (1 − eps)·B`, symmetrised from its lower triangle.
fn fiedler(b: &[Vec<u32>], n: usize, eps: f64) -> Option<(f64, Vec<f64>)> {
    // Column sums of the full (unsymmetrised) A.
    let mut col = vec![0usize; n];
    for row in b {
        for &j in row {
            col[j as usize] += 1;
        }
    }
    let degree: Vec<f64> = col
        .iter()
        .map(|&c| eps * (n - c) as f64 + c as f64)
        .collect();
    let inv_sqrt: Vec<f64> = degree.iter().map(|d| 1.0 / d.sqrt()).collect();
    // Lower-triangle entries (i ≥ j) of B, mirrored: B_sym.
    let mut sym: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (i, row) in b.iter().enumerate() {
        for &j in row {
            let j = j as usize;
            if j <= i {
                sym[i].push(j as u32);
                if j != i {
                    sym[j].push(i as u32);
                }
            }
        }
    }
    let apply = |x: &[f64], out: &mut [f64]| {
        let y: Vec<f64> = x.iter().zip(&inv_sqrt).map(|(a, b)| a * b).collect();
        let total: f64 = y.iter().sum();
        for i in 0..n {
            let sparse: f64 = sym[i].iter().map(|&j| y[j as usize]).sum();
            let ay = eps * total + (1.0 - eps) * sparse;
            out[i] = x[i] - inv_sqrt[i] * ay;
        }
    };
    let (lambda, vector) = if n <= 400 {
        dense_second(n, &apply)
    } else {
        lanczos_second(n, &apply)
    }?;
    Some((
        lambda,
        vector.iter().zip(&inv_sqrt).map(|(v, s)| v * s).collect(),
    ))
}

type Operator<'a> = dyn Fn(&[f64], &mut [f64]) + 'a;

/// Second-smallest eigenpair of a symmetric operator by forming its matrix.
fn dense_second(n: usize, apply: &Operator<'_>) -> Option<(f64, Vec<f64>)> {
    let mut m = DMatrix::<f64>::zeros(n, n);
    let mut e = vec![0f64; n];
    let mut out = vec![0f64; n];
    for j in 0..n {
        e[j] = 1.0;
        apply(&e, &mut out);
        e[j] = 0.0;
        m.set_column(j, &DVector::from_column_slice(&out));
    }
    let eig = SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let k = *order.get(1)?;
    Some((
        eig.eigenvalues[k],
        eig.eigenvectors.column(k).iter().copied().collect(),
    ))
}

/// Second-smallest eigenpair by Lanczos with full reorthogonalisation. The Krylov space grows
/// (80, 160, 320, … steps, never restarted) until the Ritz pair's residual is small or the
/// space is the whole space.
fn lanczos_second(n: usize, apply: &Operator<'_>) -> Option<(f64, Vec<f64>)> {
    let mut krylov = Krylov::new(n);
    let mut steps = 80.min(n);
    loop {
        let exhausted = !krylov.extend(steps, apply);
        let (lambda, v, residual) = krylov.second_ritz_pair(apply)?;
        if residual < 1e-7 || exhausted || krylov.len() >= n {
            return Some((lambda, v));
        }
        steps = (steps * 2).min(n);
    }
}

/// An orthonormal Krylov basis with the Lanczos tridiagonal coefficients.
struct Krylov {
    basis: Vec<Vec<f64>>,
    alpha: Vec<f64>,
    beta: Vec<f64>,
    /// The next (unnormalised) residual vector, once the last basis vector has been applied.
    next: Option<Vec<f64>>,
}

impl Krylov {
    /// A basis holding one deterministic start vector (splitmix64 in [-1, 1]).
    fn new(n: usize) -> Self {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut q: Vec<f64> = (0..n)
            .map(|_| {
                state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = state;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                ((z ^ (z >> 31)) as f64 / u64::MAX as f64) * 2.0 - 1.0
            })
            .collect();
        normalise(&mut q);
        Krylov {
            basis: vec![q],
            alpha: Vec::new(),
            beta: Vec::new(),
            next: None,
        }
    }

    /// Number of Lanczos steps taken (the size of the tridiagonal matrix).
    fn len(&self) -> usize {
        self.alpha.len()
    }

    /// Takes steps until there are `steps` of them. Returns false when the space became
    /// invariant (no further direction exists).
    fn extend(&mut self, steps: usize, apply: &Operator<'_>) -> bool {
        let n = self.basis[0].len();
        while self.alpha.len() < steps {
            if let Some(w) = self.next.take() {
                let norm = dot(&w, &w).sqrt();
                if norm < 1e-12 {
                    return false;
                }
                self.beta.push(norm);
                self.basis.push(w.iter().map(|x| x / norm).collect());
            }
            let last = self.basis.last().expect("the basis starts with one vector");
            let mut w = vec![0f64; n];
            apply(last, &mut w);
            self.alpha.push(dot(&w, last));
            // Full reorthogonalisation (twice is enough).
            for _ in 0..2 {
                for b in &self.basis {
                    let c = dot(&w, b);
                    w.iter_mut().zip(b).for_each(|(x, y)| *x -= c * y);
                }
            }
            self.next = Some(w);
        }
        true
    }

    /// The second-smallest Ritz pair (unit vector) and its residual `‖Av − λv‖`.
    fn second_ritz_pair(&self, apply: &Operator<'_>) -> Option<(f64, Vec<f64>, f64)> {
        let m = self.alpha.len();
        let n = self.basis[0].len();
        let mut t = DMatrix::<f64>::zeros(m, m);
        for i in 0..m {
            t[(i, i)] = self.alpha[i];
            if i + 1 < m {
                t[(i, i + 1)] = self.beta[i];
                t[(i + 1, i)] = self.beta[i];
            }
        }
        let eig = SymmetricEigen::new(t);
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let k = *order.get(1)?;
        let mut v = vec![0f64; n];
        for (i, b) in self.basis.iter().enumerate().take(m) {
            let c = eig.eigenvectors[(i, k)];
            v.iter_mut().zip(b).for_each(|(x, y)| *x += c * y);
        }
        normalise(&mut v);
        let mut w = vec![0f64; n];
        apply(&v, &mut w);
        let lambda = eig.eigenvalues[k];
        let residual = w
            .iter()
            .zip(&v)
            .map(|(a, b)| (a - lambda * b).powi(2))
            .sum::<f64>()
            .sqrt();
        Some((lambda, v, residual))
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn normalise(v: &mut [f64]) {
    let n = dot(v, v).sqrt().max(1e-300);
    v.iter_mut().for_each(|x| *x /= n);
}

/// Connected components of `set` (local ids) over `conn`, each ascending, by smallest member.
fn components(set: &[u32], conn: &[Vec<u32>]) -> Vec<Vec<u32>> {
    let inside: std::collections::HashSet<u32> = set.iter().copied().collect();
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for &start in set {
        if !seen.insert(start) {
            continue;
        }
        let mut stack = vec![start];
        let mut comp = Vec::new();
        while let Some(i) = stack.pop() {
            comp.push(i);
            for &j in &conn[i as usize] {
                if inside.contains(&j) && seen.insert(j) {
                    stack.push(j);
                }
            }
        }
        comp.sort_unstable();
        out.push(comp);
    }
    out
}

/// Representative points of every superpoint's voxels.
fn representative_members(scene: &Scene, stats: &SuperpointStats) -> Vec<Vec<u32>> {
    let mut members = vec![Vec::new(); scene.num_superpoints()];
    for &r in &stats.representatives {
        members[scene.superpoint[r as usize] as usize].push(r);
    }
    members
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanczos_agrees_with_the_dense_solver() {
        // A ring with chords plus eps everywhere: a connected, non-trivial spectrum.
        let n = 450;
        let b: Vec<Vec<u32>> = (0..n)
            .map(|i| {
                let mut r = vec![i as u32, ((i + 1) % n) as u32, ((i + n - 1) % n) as u32];
                if i % 7 == 0 {
                    r.push(((i * 13) % n) as u32);
                }
                r
            })
            .collect();
        let eps = 1e-5;
        let mut col = vec![0usize; n];
        b.iter().flatten().for_each(|&j| col[j as usize] += 1);
        // Run both solvers through `fiedler`'s operator by calling them directly.
        let (l_dense, v_dense) = {
            let f = fiedler(&b, n, eps).unwrap();
            (f.0, f.1)
        };
        assert!(n > 400, "this size goes through Lanczos");
        // Dense reference on the same operator.
        let degree: Vec<f64> = col
            .iter()
            .map(|&c| eps * (n - c) as f64 + c as f64)
            .collect();
        let inv: Vec<f64> = degree.iter().map(|d| 1.0 / d.sqrt()).collect();
        let mut sym = vec![Vec::new(); n];
        for (i, row) in b.iter().enumerate() {
            for &j in row {
                let j = j as usize;
                if j <= i {
                    sym[i].push(j);
                    if j != i {
                        sym[j].push(i);
                    }
                }
            }
        }
        let apply = |x: &[f64], out: &mut [f64]| {
            let y: Vec<f64> = x.iter().zip(&inv).map(|(a, b)| a * b).collect();
            let t: f64 = y.iter().sum();
            for i in 0..n {
                let s: f64 = sym[i].iter().map(|&j| y[j]).sum();
                out[i] = x[i] - inv[i] * (eps * t + (1.0 - eps) * s);
            }
        };
        let (l_ref, v_ref) = dense_second(n, &apply).unwrap();
        assert!((l_dense - l_ref).abs() < 1e-8, "{l_dense} vs {l_ref}");
        let v_ref: Vec<f64> = v_ref.iter().zip(&inv).map(|(v, s)| v * s).collect();
        let cos =
            dot(&v_dense, &v_ref).abs() / (dot(&v_dense, &v_dense) * dot(&v_ref, &v_ref)).sqrt();
        assert!(cos > 0.999, "eigenvectors differ: |cos| = {cos}");
    }

    #[test]
    fn components_split_disconnected_sets() {
        let conn = vec![vec![0, 1], vec![0, 1], vec![2, 3], vec![2, 3], vec![4]];
        assert_eq!(
            components(&[0, 1, 3, 4], &conn),
            vec![vec![0, 1], vec![3], vec![4]]
        );
    }
}
