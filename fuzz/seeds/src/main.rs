//! Writes the seed corpus of the fuzz targets: one folder per target under the folder given on
//! the command line, each with small valid inputs (and a few near misses) of what the target
//! reads. The reward-request target also loads `scene_file/row.safetensors` as its scene.

use std::error::Error;
use std::path::{Path, PathBuf};

use foundobj_core::ply::{PlyEncoding, write_ply_to};
use foundobj_core::scene_file::write_scene;
use foundobj_core::{Csr, Features, Mesh, Scene};
use foundobj_proto::arrays::{f32_bytes, u32_bytes};
use foundobj_proto::v1 as pb;
use pb::reward_request::Call;
use prost::Message;

type Result<T> = std::result::Result<T, Box<dyn Error>>;

/// Objects in the row scene.
const OBJECTS: usize = 5;
/// Superpoints (vertical strips) per object.
const PER_OBJECT: usize = 4;
/// The floor's superpoint id (impossible: below the height band, many voxels).
const FLOOR: u32 = (OBJECTS * PER_OBJECT) as u32;
/// Feature dimension of the row scene.
const DIM: usize = 8;

fn main() -> Result<()> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: foundobj-fuzz-seeds OUT_DIR")?,
    );
    ply(&folder(&out, "ply")?)?;
    scene_file(&folder(&out, "scene_file")?)?;
    importers(&folder(&out, "importers")?)?;
    reward_request(&folder(&out, "reward_request")?)?;
    trajectory_batch(&folder(&out, "trajectory_batch")?)?;
    Ok(())
}

fn folder(out: &Path, name: &str) -> Result<PathBuf> {
    let dir = out.join(name);
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> Result<()> {
    Ok(std::fs::write(dir.join(name), bytes)?)
}

/// Deterministic pseudo-random numbers in [-1, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// A row of touching flat objects (four 0.12 m × 0.24 m strips each, 2 cm point spacing,
/// 0.3 m above the floor) on a coarse floor; features are an object prototype plus noise.
fn row_scene() -> Scene {
    let k = OBJECTS * PER_OBJECT + 1;
    let mut xyz = Vec::new();
    let mut superpoint = Vec::new();
    for s in 0..OBJECTS * PER_OBJECT {
        for ix in 0..6 {
            for iz in 0..12 {
                xyz.push([
                    s as f32 * 0.12 + ix as f32 * 0.02 + 0.01,
                    0.0,
                    0.3 + iz as f32 * 0.02,
                ]);
                superpoint.push(s as u32);
            }
        }
    }
    for ix in 0..30 {
        for iy in 0..5 {
            xyz.push([ix as f32 * 0.08, -0.3 + iy as f32 * 0.08, 0.0]);
            superpoint.push(FLOOR);
        }
    }
    let n = xyz.len();
    let rows: Vec<Vec<u32>> = (0..k as u32)
        .map(|s| match s {
            FLOOR => Vec::new(),
            0 => vec![1],
            s if s + 1 == FLOOR => vec![s - 1],
            s => vec![s - 1, s + 1],
        })
        .collect();
    let adjacency = Csr::from_rows(&rows);
    let mut rng = Lcg(7);
    let prototypes: Vec<Vec<f32>> = (0..OBJECTS)
        .map(|_| (0..DIM).map(|_| rng.next()).collect())
        .collect();
    let floor = vec![0.5; DIM];
    let mut data = Vec::with_capacity(k * DIM);
    for s in 0..k {
        for &b in prototypes.get(s / PER_OBJECT).unwrap_or(&floor) {
            data.push(b + 0.35 * rng.next());
        }
    }
    Scene {
        name: "row".into(),
        xyz,
        rgb: vec![[128, 128, 128]; n],
        normal: vec![[0.0, 1.0, 0.0]; n],
        superpoint,
        sp_feature: Some(Features::new(k, DIM, data).expect("k × DIM values")),
        neighbours: adjacency.clone(),
        adjacency,
        faces: None,
    }
}

/// Four points, two superpoints, one face, no features.
fn tiny_scene() -> Scene {
    let rows = vec![vec![1u32], vec![0]];
    Scene {
        name: "tiny".into(),
        xyz: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.5],
            [0.0, 1.0, 0.5],
        ],
        rgb: vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]],
        normal: vec![[0.0, 0.0, 1.0]; 4],
        superpoint: vec![0, 0, 1, 1],
        sp_feature: None,
        neighbours: Csr::from_rows(&rows),
        adjacency: Csr::from_rows(&rows),
        faces: Some(vec![[0, 1, 2], [0, 2, 3]]),
    }
}

fn ply(dir: &Path) -> Result<()> {
    let mesh = Mesh {
        vertices: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.25],
        ],
        colors: Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]]),
        alpha: Some(vec![255, 128, 0, 7]),
        normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
        faces: vec![[0, 1, 2], [0, 2, 3]],
    };
    for (name, encoding) in [
        ("quad_ascii.ply", PlyEncoding::Ascii),
        ("quad_le.ply", PlyEncoding::BinaryLittleEndian),
        ("quad_be.ply", PlyEncoding::BinaryBigEndian),
    ] {
        let mut bytes = Vec::new();
        write_ply_to(&mut bytes, &mesh, encoding)?;
        write(dir, name, bytes)?;
    }
    // Header features the writer never uses: comments, an unknown element, extra scalar and
    // list properties, sized type names, double coordinates, a quad face.
    write(
        dir,
        "extras_ascii.ply",
        "ply\nformat ascii 1.0\ncomment fuzz seed\nobj_info none\nelement vertex 4\n\
         property float64 x\nproperty float64 y\nproperty float64 z\nproperty uint16 red\n\
         property uint16 green\nproperty uint16 blue\nproperty float confidence\n\
         element face 1\nproperty list uint8 int32 vertex_index\nproperty uchar flags\n\
         element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n\
         0 0 0 65535 0 0 0.5\n1 0 0 0 65535 0 0.5\n1 1 0 0 0 65535 0.5\n0 1 0 9 9 9 0.5\n\
         4 0 1 2 3 7\n0 1\n",
    )?;
    write(
        dir,
        "float_colour_ascii.ply",
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
         property float z\nproperty float r\nproperty float g\nproperty float b\n\
         property float a\nproperty list uchar float unused\nend_header\n\
         0 0 0 1 0 0 1 2 0.5 0.5\n1 0 0 0 1 0 1 0\n0 1 0 0 0 1 1 1 3\n",
    )?;
    Ok(())
}

fn scene_file(dir: &Path) -> Result<()> {
    write_scene(&dir.join("row.safetensors"), &row_scene())?;
    write_scene(&dir.join("tiny.safetensors"), &tiny_scene())?;
    Ok(())
}

fn npy<T: npyz::Serialize + npyz::AutoSerialize + Copy>(
    shape: &[u64],
    data: &[T],
) -> Result<Vec<u8>> {
    use npyz::WriterBuilder;
    let mut out = Vec::new();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut out)
        .begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()?;
    Ok(out)
}

/// Importer seeds: the first byte picks the parser (see `fuzz_targets/importers.rs`).
fn importers(dir: &Path) -> Result<()> {
    let seed = |name: &str, which: u8, file: &[u8]| -> Result<()> {
        let mut bytes = vec![which];
        bytes.extend_from_slice(file);
        write(dir, name, bytes)
    };
    seed(
        "segs.json",
        0,
        br#"{"params":{"kThresh":0.01,"segMinVerts":20},"sceneId":"scene0000_00","segIndices":[0,0,1,2,2,7,42,1000]}"#,
    )?;
    seed(
        "aggregation.json",
        1,
        br#"{"sceneId":"scannet.scene0000_00","appId":"Aggregator.v2","segGroups":[{"id":0,"objectId":0,"segments":[0,1],"label":"chair"},{"id":1,"objectId":1,"segments":[2,42],"label":"table"},{"id":2,"objectId":2,"segments":[7],"label":"unknown"}],"segmentsFile":"scannet.scene0000_00_vh_clean_2.0.010000.segs.json"}"#,
    )?;
    seed(
        "labels.tsv",
        2,
        b"id\traw_category\tcategory\tcount\tnyu40id\teigen13id\tnyuClass\n\
          1\twall\twall\t8277\t1\t12\twall\n2\tchair\tchair\t4646\t5\t11\tchair\n\
          3\tbooks\tbook\t1678\t\t2\tbooks\n",
    )?;
    seed(
        "meta.txt",
        3,
        b"colorHeight = 968\naxisAlignment = 0.945519 0.325568 0.000000 -5.384390 \
          -0.325568 0.945519 0.000000 -2.871780 0.000000 0.000000 1.000000 -0.064350 \
          0.000000 0.000000 0.000000 1.000000\nsceneType = Apartment\n",
    )?;
    // Contact lists 0:[1], 1:[0,2], 2:[1], then the 3 × 3 distance adjacency.
    let mut nb = u32_bytes([3, 0, 1, 1, 1, 2, 0, 2, 2, 1, 1, 3]);
    nb.extend_from_slice(&[0, 1, 1, 1, 0, 1, 1, 1, 0]);
    seed("neighbours.npz", 4, &nb)?;
    let feats: Vec<u8> = f32_bytes((0..12).map(|i| i as f32 * 0.25));
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![3, 4], &feats)?;
    seed(
        "features.safetensors",
        5,
        &safetensors::serialize([("feats", view)], None)?,
    )?;
    let points: Vec<f32> = (0..48).map(|i| i as f32 * 0.5).collect();
    seed("points_f32.npy", 6, &npy(&[4, 12], &points)?)?;
    seed(
        "points_f64.npy",
        6,
        &npy(&[2, 3], &[1.5f64, 2.0, 3.0, 4.0, 5.0, 6.25])?,
    )?;
    seed("superpoints_i64.npy", 7, &npy(&[4], &[0i64, 0, 1, 2])?)?;
    seed("superpoints_u8.npy", 7, &npy(&[2, 2], &[0u8, 1, 2, 255])?)?;
    Ok(())
}

fn request(call: Call) -> Vec<u8> {
    pb::RewardRequest { call: Some(call) }.encode_to_vec()
}

fn score(candidates: &[(&str, Vec<u32>)]) -> Vec<u8> {
    score_banked(candidates, Vec::new())
}

/// A Score request that brings `banks`.
fn score_banked(candidates: &[(&str, Vec<u32>)], banks: Vec<pb::SceneBank>) -> Vec<u8> {
    request(Call::Score(pb::ScoreRequest {
        banks,
        candidates: candidates
            .iter()
            .map(|(scene, sp)| pb::Candidate {
                scene_id: scene.to_string(),
                superpoints: sp.clone(),
            })
            .collect(),
    }))
}

fn object(o: u32) -> Vec<u32> {
    let per = PER_OBJECT as u32;
    (o * per..(o + 1) * per).collect()
}

fn inline(scene: &Scene, with_adjacency: bool) -> pb::SceneData {
    let (feature_dim, features) = match &scene.sp_feature {
        Some(f) => (f.dim as u32, f32_bytes(f.data.iter().copied())),
        None => (0, Vec::new()),
    };
    let (adj_offset, adj_id) = if with_adjacency {
        (
            u32_bytes(scene.adjacency.offset.iter().copied()),
            u32_bytes(scene.adjacency.id.iter().copied()),
        )
    } else {
        (Vec::new(), Vec::new())
    };
    pb::SceneData {
        xyz: f32_bytes(scene.xyz.iter().flatten().copied()).into(),
        superpoint: u32_bytes(scene.superpoint.iter().copied()).into(),
        feature_dim,
        features: features.into(),
        adj_offset: adj_offset.into(),
        adj_id: adj_id.into(),
        rgb: scene
            .rgb
            .iter()
            .flatten()
            .copied()
            .collect::<Vec<u8>>()
            .into(),
    }
}

fn reward_request(dir: &Path) -> Result<()> {
    write(
        dir,
        "score_objects",
        score(&[("row", object(0)), ("row", object(2))]),
    )?;
    write(
        dir,
        "score_overlapping",
        score(&[
            ("row", vec![1, 2, 3, 4, 5]),
            ("row", vec![6, 7, 8]),
            ("row", vec![FLOOR]),
        ]),
    )?;
    write(dir, "score_duplicate_id", score(&[("row", vec![1, 2, 2])]))?;
    write(
        dir,
        "score_out_of_range",
        score(&[("row", vec![FLOOR + 1])]),
    )?;
    write(dir, "score_unknown_scene", score(&[("elsewhere", vec![0])]))?;
    write(dir, "score_empty", score(&[]))?;
    let bank = |masks: Vec<Vec<u32>>, store_masks: u32| pb::SceneBank {
        scene_id: "row".into(),
        masks: masks
            .into_iter()
            .enumerate()
            .map(|(i, superpoints)| pb::BankEntry {
                superpoints,
                cost: 0.0,
                score: 1.0 - 0.1 * i as f64,
            })
            .collect(),
        store_masks,
    };
    write(
        dir,
        "score_with_bank",
        score_banked(
            &[("row", object(0)), ("row", object(1))],
            vec![bank(vec![object(0), object(2)], 3)],
        ),
    )?;
    write(
        dir,
        "score_with_bad_bank",
        score_banked(
            &[("row", object(0))],
            vec![bank(vec![vec![FLOOR + 1], vec![]], 0)],
        ),
    )?;
    write(
        dir,
        "get_bank",
        request(Call::GetBank(pb::GetBankRequest {
            scene_id: "row".into(),
        })),
    )?;
    write(
        dir,
        "reset_bank",
        request(Call::ResetBank(pb::ResetBankRequest {
            scene_id: "row".into(),
        })),
    )?;
    write(
        dir,
        "reset_all_banks",
        request(Call::ResetBank(pb::ResetBankRequest::default())),
    )?;
    write(
        dir,
        "list_scenes",
        request(Call::ListScenes(pb::ListScenesRequest {})),
    )?;
    write(
        dir,
        "load_by_id",
        request(Call::LoadScene(pb::LoadSceneRequest {
            scene_id: "row".into(),
            inline: None,
            replace: false,
        })),
    )?;
    let mut tiny = tiny_scene();
    let rows = vec![vec![1u32], vec![0]];
    tiny.sp_feature = Some(Features::new(2, 2, vec![1.0, 0.0, 0.0, 1.0])?);
    tiny.adjacency = Csr::from_rows(&rows);
    for (name, scene, adjacency) in [
        ("load_inline_tiny", &tiny, true),
        ("load_inline_tiny_computed_adjacency", &tiny_scene(), false),
    ] {
        write(
            dir,
            name,
            request(Call::LoadScene(pb::LoadSceneRequest {
                scene_id: "upload".into(),
                inline: Some(inline(scene, adjacency)),
                replace: true,
            })),
        )?;
    }
    Ok(())
}

fn trajectory_batch(dir: &Path) -> Result<()> {
    // Within the target's limits: 32 superpoints, 4 seed candidates, 3 neighbour slots, 5 steps.
    let merge = |region: &[u32], neighbours: [u32; 3], actions: [u8; 4]| pb::MergeStepRecord {
        region: u32_bytes(region.iter().copied()).into(),
        neighbours: u32_bytes(neighbours).into(),
        actions: actions.to_vec().into(),
        log_probs: f32_bytes([-0.7, -0.2, -1.5, -0.1]).into(),
        value: 0.25,
    };
    let long = pb::Trajectory {
        anchor: 3,
        seed: Some(pb::SeedStepRecord {
            candidates: u32_bytes([3, 4, 5, 6]).into(),
            action: 1,
            log_prob: -1.2,
            value: 0.5,
        }),
        merges: vec![
            merge(&[4], [3, 5, 9], [1, 0, 0, 1]),
            merge(&[3, 4], [5, 9, 31], [0, 1, 0, 0]),
        ],
        rewards: f32_bytes([0.0, 0.0, 10.0]).into(),
        dones: vec![0u8, 0, 1].into(),
        region: u32_bytes([3, 4, 5]).into(),
        verdict: Some(pb::VerdictRecord {
            success: true,
            semantic_ok: true,
            geometric_ok: false,
            cost: 0.125,
            s3d: 0.75,
            success_at_default: true,
        }),
        success_at_default: true,
    };
    let short = pb::Trajectory {
        anchor: 7,
        seed: Some(pb::SeedStepRecord {
            candidates: u32_bytes([7, 8, 0, 31]).into(),
            action: 0,
            log_prob: -0.1,
            value: -0.5,
        }),
        merges: Vec::new(),
        rewards: f32_bytes([-1.0]).into(),
        dones: vec![1u8].into(),
        region: u32_bytes([7]).into(),
        verdict: None,
        success_at_default: false,
    };
    let batch = |trajectories: Vec<pb::Trajectory>| pb::TrajectoryBatch {
        task_id: 12,
        actor_id: "actor-0".into(),
        policy_version: 3,
        trajectories,
        incarnation: 1,
        skipped: 2,
        candidates_scored: 9,
        seconds: 0.5,
        failure: None,
        timing: None,
    };
    write(
        dir,
        "valid",
        batch(vec![long.clone(), short.clone()]).encode_to_vec(),
    )?;
    let mut not_done = short.clone();
    not_done.dones = vec![0u8].into();
    let mut anchor_out = long;
    anchor_out.anchor = 32;
    write(
        dir,
        "invalid",
        batch(vec![not_done, anchor_out, short]).encode_to_vec(),
    )?;
    write(dir, "empty", batch(Vec::new()).encode_to_vec())?;
    Ok(())
}
