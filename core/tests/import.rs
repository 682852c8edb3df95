//! Importers and `prepare`: plain PLY, FoundObj's processed layout, ScanNet scan folders and
//! the synthetic dataset, each written into a dataset folder and read back.

mod common;

use std::path::Path;

use foundobj_core::dataset::Dataset;
use foundobj_core::gt::read_gt;
use foundobj_core::import::foundobj::{list_scenes, parse_neighbour_binary, read_neighbour_binary};
use foundobj_core::import::scannet::{ScanSuperpoints, import_scan, read_label_map};
use foundobj_core::import::synthetic::{Fidelity, SynthDatasetParams, write_synthetic_dataset};
use foundobj_core::import::{foundobj, open_or_create, plain};
use foundobj_core::ply::{PlyEncoding, read_ply, write_ply};
use foundobj_core::prepare::PrepareConfig;
use foundobj_core::superpoints::{SegmentParams, segment_mesh, write_segs_json};
use foundobj_core::synth::{FeatureParams, RoomParams};
use npyz::WriterBuilder;

fn write_npy<T: npyz::AutoSerialize + Copy>(path: &Path, shape: &[u64], data: &[T]) {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut out)
        .begin_nd()
        .unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
}

#[test]
fn plain_ply_is_prepared_without_features() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let mut dataset = open_or_create(&root, 0, "test").unwrap();
    let ply = common::fixtures().join("meshes/chair24765.ply");
    let name =
        plain::import_ply(&mut dataset, &ply, None, "train", &PrepareConfig::default()).unwrap();
    assert_eq!(name, "chair24765");
    let dataset = Dataset::open(&root).unwrap();
    let scene = dataset.load_scene(&name).unwrap();
    let mesh = read_ply(&ply).unwrap();
    assert_eq!(scene.xyz, mesh.vertices, "vertex order and count are kept");
    assert_eq!(scene.faces.as_deref(), Some(mesh.faces.as_slice()));
    assert!(scene.sp_feature.is_none());
    assert!(!dataset.has_features(&name));
    assert!(scene.num_superpoints() > 1);
    assert!(dataset.gt_path(&name).is_none());
}

#[test]
fn point_cloud_ply_gets_normals_and_knn_superpoints() {
    let dir = tempfile::tempdir().unwrap();
    let mut mesh = read_ply(&common::fixtures().join("meshes/bunny.ply")).unwrap();
    mesh.faces.clear();
    let ply = dir.path().join("cloud.ply");
    write_ply(&ply, &mesh, PlyEncoding::BinaryBigEndian).unwrap();
    let mut dataset = open_or_create(&dir.path().join("ds"), 0, "test").unwrap();
    let config = PrepareConfig {
        segment: SegmentParams::scannet(),
        voxel_collapse: None,
        ..PrepareConfig::default()
    };
    plain::import_ply(&mut dataset, &ply, Some("bunny_cloud"), "val", &config).unwrap();
    let scene = dataset.load_scene("bunny_cloud").unwrap();
    assert!(scene.faces.is_none());
    assert!(
        scene
            .normal
            .iter()
            .all(|n| ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-3)
    );
    assert!(scene.num_superpoints() > 5, "{}", scene.num_superpoints());
    assert_eq!(dataset.split("val").unwrap(), &["bunny_cloud".to_string()]);
}

/// Writes FoundObj's neighbour binary for `lists` (by raw id) and a dense `m × m` adjacency.
fn write_neighbour_binary(
    path: &Path,
    lists: &[(u32, Vec<u32>)],
    m: usize,
    adjacent: &[(usize, usize)],
) {
    let mut bytes = Vec::new();
    bytes.extend((lists.len() as u32).to_le_bytes());
    for (sp, ids) in lists {
        bytes.extend(sp.to_le_bytes());
        bytes.extend((ids.len() as u32).to_le_bytes());
        ids.iter().for_each(|i| bytes.extend(i.to_le_bytes()));
    }
    bytes.extend((m as u32).to_le_bytes());
    let mut dense = vec![0u8; m * m];
    for i in 0..m {
        dense[i * m + i] = 1;
    }
    for &(a, b) in adjacent {
        dense[a * m + b] = 1;
        dense[b * m + a] = 1;
    }
    bytes.extend(dense);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn foundobj_layout_keeps_its_superpoints_graphs_features_and_gt() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("scannet");
    for sub in [
        "processed_aligns/train",
        "superpoints",
        "superpoint_neighbors",
        "dinov2b14_spfeats",
    ] {
        std::fs::create_dir_all(root.join(sub)).unwrap();
    }
    // 3 superpoints on a line of 30 points; points 20.. belong to instance 4 of class 5 (chair).
    let n = 30usize;
    let mut rows = Vec::new();
    for i in 0..n {
        let sem = if i >= 20 { 5.0 } else { 1.0 };
        let inst = if i >= 20 { 4.0 } else { -1.0 };
        rows.extend([
            i as f32 * 0.01,
            0.0,
            0.0,
            10.0,
            20.0,
            30.0,
            0.0,
            0.0,
            1.0,
            0.0,
            sem,
            inst,
        ]);
    }
    write_npy(
        &root.join("processed_aligns/train/0007_00.npy"),
        &[n as u64, 12],
        &rows,
    );
    let sp: Vec<i32> = (0..n).map(|i| (i / 10) as i32).collect();
    write_npy(
        &root.join("superpoints/scene0007_00_sp.npy"),
        &[n as u64],
        &sp,
    );
    write_neighbour_binary(
        &root.join("superpoint_neighbors/0007_00.npz"),
        &[(0, vec![1]), (1, vec![2, 0]), (2, vec![1])],
        3,
        &[(0, 1), (1, 2)],
    );
    let feats: Vec<f32> = (0..3 * 4).map(|v| v as f32).collect();
    write_npy(
        &root.join("dinov2b14_spfeats/scene0007_00.npy"),
        &[3, 4],
        &feats,
    );

    let scenes = list_scenes(&root).unwrap();
    assert_eq!(scenes.len(), 1);
    assert_eq!(scenes[0].name, "scene0007_00");
    assert_eq!(foundobj::feature_dim(&root, &scenes).unwrap(), 4);
    let mut dataset = open_or_create(&dir.path().join("ds"), 4, "test").unwrap();
    assert!(
        foundobj::import_scene(&mut dataset, &root, &scenes[0], &PrepareConfig::default()).unwrap()
    );
    dataset.save_manifest().unwrap();
    let dataset = Dataset::open(&dir.path().join("ds")).unwrap();
    let scene = dataset.load_scene("scene0007_00").unwrap();
    assert_eq!(scene.num_superpoints(), 3);
    assert_eq!(
        scene.neighbours.row(1),
        &[2, 0],
        "contact lists keep the file's order"
    );
    assert_eq!(scene.adjacency.row(1), &[0, 2]);
    assert_eq!(
        scene.sp_feature.as_ref().unwrap().row(2),
        &[8.0, 9.0, 10.0, 11.0]
    );
    assert_eq!(scene.rgb[0], [10, 20, 30]);
    let gt = read_gt(&dataset.gt_path("scene0007_00").unwrap()).unwrap();
    assert_eq!(gt[0], 0);
    assert_eq!(gt[25], 5 * 1000 + 4 + 1);
}

#[test]
fn neighbour_binary_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("0000_00.npz");
    write_neighbour_binary(&p, &[(0, vec![1])], 2, &[]);
    let g = read_neighbour_binary(&p).unwrap();
    assert_eq!(g.neighbours.row(0), &[1]);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
    let err = read_neighbour_binary(&p).unwrap_err().to_string();
    assert!(
        err.contains("0000_00.npz") && err.contains("truncated"),
        "{err}"
    );
    write_neighbour_binary(&p, &[(0, vec![5])], 2, &[]);
    let err = read_neighbour_binary(&p).unwrap_err().to_string();
    assert!(err.contains("beyond M = 2"), "{err}");
}

/// Found by the `importers` fuzz target: a count of 2³² − 1 lists in a 6-byte file made the
/// reader reserve 128 GiB up front (an abort) instead of reporting the truncation.
#[test]
fn neighbour_binary_with_a_huge_count_is_refused_without_reserving_it() {
    let bytes = [0xff, 0xff, 0xff, 0xff, 0x04, 0x02];
    let err = parse_neighbour_binary(&bytes, Path::new("0000_00.npz"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("0000_00.npz") && err.contains("truncated"),
        "{err}"
    );
}

#[test]
fn scannet_scan_is_aligned_and_its_gt_encoded() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scene0042_00");
    std::fs::create_dir_all(&scan).unwrap();
    let mesh = read_ply(&common::fixtures().join("meshes/chair24765.ply")).unwrap();
    write_ply(
        &scan.join("scene0042_00_vh_clean_2.ply"),
        &mesh,
        PlyEncoding::BinaryLittleEndian,
    )
    .unwrap();
    let segs = segment_mesh(&mesh.vertices, &mesh.faces, None, &SegmentParams::scannet()).unwrap();
    write_segs_json(
        &scan.join("scene0042_00_vh_clean_2.0.010000.segs.json"),
        0.01,
        20,
        "scene0042_00_vh_clean_2",
        &segs,
    )
    .unwrap();
    let first = segs[0];
    let agg = serde_json::json!({"sceneId": "scannet.scene0042_00", "segGroups": [
        {"id": 0, "objectId": 0, "segments": [first], "label": "office chair"},
        {"id": 1, "objectId": 1, "segments": [], "label": "unknown thing"}]});
    std::fs::write(scan.join("scene0042_00.aggregation.json"), agg.to_string()).unwrap();
    std::fs::write(
        scan.join("scene0042_00.txt"),
        "axisAlignment = 1 0 0 10 0 1 0 0 0 0 1 0 0 0 0 1\nsceneType = Office\n",
    )
    .unwrap();
    let tsv = dir.path().join("labels.tsv");
    std::fs::write(
        &tsv,
        "id\traw_category\tcategory\tcount\tnyuId\tnyu40id\n1\toffice chair\tchair\t9\t5\t5\n",
    )
    .unwrap();
    let labels = read_label_map(&tsv).unwrap();
    let mut dataset = open_or_create(&dir.path().join("ds"), 0, "test").unwrap();
    let name = import_scan(
        &mut dataset,
        &scan,
        "train",
        ScanSuperpoints::Official,
        Some(&labels),
        &PrepareConfig::default(),
    )
    .unwrap();
    let scene = dataset.load_scene(&name).unwrap();
    assert_eq!(scene.xyz.len(), mesh.len());
    assert!(
        (scene.xyz[0][0] - (mesh.vertices[0][0] + 10.0)).abs() < 1e-4,
        "axis alignment applied"
    );
    let official = segs.iter().collect::<std::collections::BTreeSet<_>>().len();
    assert_eq!(scene.num_superpoints(), official, "official segments kept");
    let gt = read_gt(&dataset.gt_path(&name).unwrap()).unwrap();
    for (v, &s) in segs.iter().enumerate() {
        assert_eq!(gt[v], if s == first { 5001 } else { 0 });
    }
    let err = import_scan(
        &mut dataset,
        dir.path(),
        "train",
        ScanSuperpoints::Compute,
        None,
        &PrepareConfig::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("vh_clean_2.ply"), "{err}");
}

fn small_synth(seed: u64) -> SynthDatasetParams {
    SynthDatasetParams {
        scenes: 2,
        seed,
        val_scenes: None,
        room: RoomParams {
            min_points: 10_000,
            max_points: 20_000,
            ..RoomParams::default()
        },
        features: FeatureParams::default(),
        prepare: PrepareConfig::default(),
        fidelity: Fidelity::Parts,
        force: false,
    }
}

#[test]
fn synthetic_dataset_is_complete_and_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    write_synthetic_dataset(&a, &small_synth(3), &|_| {}).unwrap();
    write_synthetic_dataset(&b, &small_synth(3), &|_| {}).unwrap();
    let dataset = Dataset::open(&a).unwrap();
    assert_eq!(dataset.split("train").unwrap().len(), 1);
    assert_eq!(dataset.split("val").unwrap().len(), 1);
    for name in dataset.scene_names() {
        let scene = dataset.load_scene(&name).unwrap();
        assert_eq!(scene.sp_feature.as_ref().unwrap().dim, 32);
        let gt = read_gt(&dataset.gt_path(&name).unwrap()).unwrap();
        assert_eq!(gt.len(), scene.num_points());
        let file = format!("scenes/{name}.safetensors");
        assert_eq!(
            std::fs::read(a.join(&file)).unwrap(),
            std::fs::read(b.join(&file)).unwrap(),
            "{file} differs"
        );
    }
    let err = write_synthetic_dataset(&a, &small_synth(3), &|_| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("--force"), "{err}");
    write_synthetic_dataset(
        &a,
        &SynthDatasetParams {
            force: true,
            ..small_synth(4)
        },
        &|_| {},
    )
    .unwrap();
}
