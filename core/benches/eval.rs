//! ScanNet instance AP on one benchmark-sized scene: 81k vertices, 20 GT instances of valid
//! classes plus wall/floor void, 204 predicted masks (good, partial, duplicate, merged, void,
//! noise, too small) written as ScanNet benchmark files into a temporary folder.
//!
//! `evaluate_dirs` measures reading + evaluation end to end (the reference Python evaluator
//! takes ≈1.7 s on such a scene); `evaluate` measures the in-memory protocol alone.
//! Set `FOUNDOBJ_EVAL_BENCH_DIR` to write the files to (and keep them in) that folder instead.

// criterion_group! generates an undocumented public function.
#![allow(missing_docs)]

use std::io::Write;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use foundobj_core::eval::{
    EvalMode, ScenePred, VALID_CLASS_IDS, evaluate, evaluate_dirs, read_prediction_dir,
};
use foundobj_core::gt::{gt_value, write_gt};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 81_000;
const SCENE: &str = "scene0000_00";

/// Writes the benchmark scene: `root/gt/SCENE.txt`, `root/pred/SCENE.txt`, `root/pred/pred_mask/*`.
fn write_scene(root: &Path) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut order: Vec<u32> = (0..N as u32).collect();
    order.shuffle(&mut rng);
    let mut gt = vec![0u32; N];
    let mut k = 0;
    let mut take = |count: usize| {
        let mut part: Vec<u32> = order[k..k + count].to_vec();
        part.sort_unstable();
        k += count;
        part
    };
    let floor = take(20_000);
    let wall = take(15_000);
    for &v in &floor {
        gt[v as usize] = gt_value(2, 0);
    }
    for &v in &wall {
        gt[v as usize] = gt_value(1, 1);
    }
    let mut instances = Vec::new();
    for i in 0..20u32 {
        let size = rng.random_range(400..2_600);
        let verts = take(size);
        let label = VALID_CLASS_IDS[rng.random_range(0..VALID_CLASS_IDS.len())];
        for &v in &verts {
            gt[v as usize] = gt_value(label, i + 2);
        }
        instances.push((verts, label));
    }
    // The rest stays unannotated (0).

    let subset = |rng: &mut ChaCha8Rng, v: &[u32], keep: f64| -> Vec<u32> {
        v.iter()
            .copied()
            .filter(|_| rng.random_bool(keep))
            .collect()
    };
    let mut masks: Vec<(Vec<u32>, u32)> = Vec::new();
    for (i, (verts, label)) in instances.iter().enumerate() {
        masks.push((subset(&mut rng, verts, 0.95), *label)); // good
        masks.push((subset(&mut rng, verts, 0.9), *label)); // duplicate
        masks.push((verts[..verts.len() / 2].to_vec(), *label)); // partial
        let next = &instances[(i + 1) % instances.len()].0;
        let mut merged: Vec<u32> = verts.iter().chain(next.iter()).copied().collect();
        merged.sort_unstable();
        masks.push((merged, *label)); // merge
        let mut bleed = subset(&mut rng, verts, 0.8);
        bleed.extend(subset(&mut rng, &wall, 0.02));
        bleed.sort_unstable();
        masks.push((bleed, *label)); // object + a bit of wall
        masks.push((verts[..60.min(verts.len())].to_vec(), *label)); // too small
    }
    while masks.len() < 164 {
        let src = if masks.len().is_multiple_of(2) {
            &floor
        } else {
            &wall
        };
        let start = rng.random_range(0..src.len() - 3_000);
        masks.push((
            src[start..start + rng.random_range(200..3_000)].to_vec(),
            39,
        )); // void
    }
    while masks.len() < 204 {
        let mut blob: Vec<u32> = (0..rng.random_range(150..2_000))
            .map(|_| rng.random_range(0..N as u32))
            .collect();
        blob.sort_unstable();
        blob.dedup();
        masks.push((blob, VALID_CLASS_IDS[masks.len() % 18])); // noise
    }
    masks.shuffle(&mut rng);

    std::fs::create_dir_all(root.join("gt")).unwrap();
    std::fs::create_dir_all(root.join("pred/pred_mask")).unwrap();
    write_gt(&root.join(format!("gt/{SCENE}.txt")), &gt).unwrap();
    let mut list = String::new();
    // ScanNet's export_ids format: "%d\n" per vertex.
    let mut bits: Vec<u8> = b"0\n".repeat(N);
    for (j, (verts, label)) in masks.iter().enumerate() {
        let rel = format!("pred_mask/{SCENE}_{j:03}.txt");
        for &v in verts {
            bits[2 * v as usize] = b'1';
        }
        std::fs::File::create(root.join("pred").join(&rel))
            .and_then(|mut f| f.write_all(&bits))
            .unwrap();
        for &v in verts {
            bits[2 * v as usize] = b'0';
        }
        let score: f64 = rng.random_range(0.0..1.0);
        list += &format!("{rel} {label} {score:.6}\n");
    }
    std::fs::write(root.join(format!("pred/{SCENE}.txt")), list).unwrap();
}

fn bench(c: &mut Criterion) {
    let tmp;
    let root = match std::env::var_os("FOUNDOBJ_EVAL_BENCH_DIR") {
        Some(dir) => std::path::PathBuf::from(dir),
        None => {
            tmp = tempfile::tempdir().unwrap();
            tmp.path().to_path_buf()
        }
    };
    write_scene(&root);
    let (gt_dir, pred_dir) = (root.join("gt"), root.join("pred"));
    for mode in [EvalMode::ClassAgnostic, EvalMode::PerClass] {
        let r = evaluate_dirs(&gt_dir, &pred_dir, mode).unwrap();
        println!(
            "{mode:?}: AP {:.6} AP50 {:.6} AP25 {:.6}",
            r.ap, r.ap50, r.ap25
        );
    }

    let mut g = c.benchmark_group("eval_81k_204masks");
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(4));
    g.bench_function("evaluate_dirs_class_agnostic", |b| {
        b.iter(|| evaluate_dirs(&gt_dir, &pred_dir, EvalMode::ClassAgnostic).unwrap())
    });
    g.bench_function("evaluate_dirs_per_class", |b| {
        b.iter(|| evaluate_dirs(&gt_dir, &pred_dir, EvalMode::PerClass).unwrap())
    });
    g.bench_function("read_prediction_dir", |b| {
        b.iter(|| read_prediction_dir(&gt_dir, &pred_dir).unwrap())
    });
    let scenes = read_prediction_dir(&gt_dir, &pred_dir).unwrap();
    let refs: Vec<(&[u32], &ScenePred)> =
        scenes.iter().map(|s| (s.gt.as_slice(), &s.pred)).collect();
    g.bench_function("evaluate_in_memory_class_agnostic", |b| {
        b.iter(|| evaluate(&refs, EvalMode::ClassAgnostic).unwrap())
    });
    g.bench_function("evaluate_in_memory_per_class", |b| {
        b.iter(|| evaluate(&refs, EvalMode::PerClass).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
