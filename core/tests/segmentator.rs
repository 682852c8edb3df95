//! Superpoints: agreement with ScanNet's `Segmentator` on the fixture meshes, FoundObj's
//! colour weight, the point-cloud variant, the voxel collapse and segs.json files.

mod common;

use foundobj_core::Error;
use foundobj_core::ply::read_ply;
use foundobj_core::superpoints::{
    EdgeWeight, SegmentParams, read_segs_json, relabel_consecutive, segment_mesh, segment_points,
    voxel_collapse, write_segs_json,
};

/// Relabels by first occurrence (the fixtures' convention).
fn canon(labels: &[u32]) -> Vec<u32> {
    let mut map = std::collections::HashMap::new();
    labels
        .iter()
        .map(|l| {
            let k = map.len() as u32;
            *map.entry(*l).or_insert(k)
        })
        .collect()
}

fn check_fixture(mesh: &str, canon_file: &str, segments: usize) {
    let dir = common::fixtures();
    let m = read_ply(&dir.join("meshes").join(mesh)).unwrap();
    let ids = segment_mesh(&m.vertices, &m.faces, None, &SegmentParams::scannet()).unwrap();
    // Root ids, as ScanNet writes them: every id is a vertex that is its own root.
    for &r in &ids {
        assert_eq!(ids[r as usize], r, "{mesh}: id {r} is not a root");
    }
    let expected: Vec<u32> = std::fs::read_to_string(dir.join("segmentator").join(canon_file))
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect();
    assert_eq!(expected.len(), m.vertices.len());
    let got = canon(&ids);
    let diff = got.iter().zip(&expected).filter(|(a, b)| a != b).count();
    assert_eq!(
        diff, 0,
        "{mesh}: {diff} vertices differ from ScanNet's partition"
    );
    let (relabelled, k) = relabel_consecutive(&ids);
    assert_eq!(k, segments, "{mesh}: segment count");
    assert_eq!(canon(&relabelled), expected);
    // Sorted-unique relabelling keeps root order.
    let mut roots = ids.clone();
    roots.sort_unstable();
    roots.dedup();
    for (v, &r) in ids.iter().enumerate() {
        assert_eq!(roots[relabelled[v] as usize], r);
    }
}

#[test]
fn bunny_matches_scannet_segmentator() {
    check_fixture("bunny.ply", "bunny.k0.01_m20.canon.txt", 80);
}

#[test]
fn chair_matches_scannet_segmentator() {
    check_fixture("chair24765.ply", "chair24765.k0.01_m20.canon.txt", 15);
}

/// Two 1 m squares meeting at a right-angle fold along x = 0 (floor z = 0 for x ≥ 0, wall
/// x = 0 for z ≥ 0), 20 × 20 quads each, sharing the fold's vertices. Returns the mesh and
/// which vertices are on the wall (strictly above the fold).
fn fold(n: u32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>, Vec<bool>) {
    let mut v = Vec::new();
    let mut wall = Vec::new();
    // Grid index (i, j): i = 0..=2n runs from the top of the wall (i = 0) down to the fold
    // (i = n) and out along the floor (i = 2n); j along y.
    for i in 0..=2 * n {
        for j in 0..=n {
            let y = j as f32 / n as f32;
            let s = i as f32 / n as f32;
            if i <= n {
                v.push([0.0, y, 1.0 - s]);
            } else {
                v.push([s - 1.0, y, 0.0]);
            }
            wall.push(i < n);
        }
    }
    let id = |i: u32, j: u32| i * (n + 1) + j;
    let mut f = Vec::new();
    for i in 0..2 * n {
        for j in 0..n {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    (v, f, wall)
}

fn segments(ids: &[u32]) -> usize {
    relabel_consecutive(ids).1
}

#[test]
fn foundobj_weight_merges_by_colour() {
    let (v, f, wall) = fold(20);
    let uniform = vec![[180u8, 180, 180]; v.len()];
    let two_tone: Vec<[u8; 3]> = wall
        .iter()
        .map(|&w| if w { [200, 40, 40] } else { [40, 40, 200] })
        .collect();
    let params = SegmentParams {
        k_thresh: 0.005,
        seg_min_verts: 20,
        weight: EdgeWeight::Foundobj,
    };

    // ScanNet's weight sees the fold whatever the colours.
    let scannet = SegmentParams {
        weight: EdgeWeight::Scannet,
        ..params
    };
    let s = segment_mesh(&v, &f, None, &scannet).unwrap();
    assert_eq!(segments(&s), 2, "normal-only weight splits the fold");

    // Same colour everywhere: every FoundObj weight is 0, one segment.
    let u = segment_mesh(&v, &f, Some(&uniform), &params).unwrap();
    assert_eq!(segments(&u), 1, "uniform colour merges across the fold");

    // Different colours on the two sides: the fold separates them again.
    let t = segment_mesh(&v, &f, Some(&two_tone), &params).unwrap();
    assert_eq!(segments(&t), 2);
    let wall_root = t[0];
    for (i, &w) in wall.iter().enumerate() {
        if w {
            assert_eq!(t[i], wall_root, "wall vertex {i}");
        } else if v[i][0] > 0.0 {
            assert_ne!(t[i], wall_root, "floor vertex {i}");
        }
    }

    // A coplanar colour change is invisible to the FoundObj weight (normal term is 0).
    let flat: Vec<[f32; 3]> = (0..=20u32)
        .flat_map(|i| (0..=20u32).map(move |j| [i as f32 * 0.05, j as f32 * 0.05, 0.0]))
        .collect();
    let flat_colours: Vec<[u8; 3]> = flat
        .iter()
        .map(|p| if p[0] < 0.5 { [255, 0, 0] } else { [0, 0, 255] })
        .collect();
    let ff: Vec<[u32; 3]> = f.iter().take(800).copied().collect();
    let c = segment_mesh(&flat, &ff, Some(&flat_colours), &params).unwrap();
    assert_eq!(segments(&c), 1);

    // Colours are required.
    let err = segment_mesh(&v, &f, None, &params).unwrap_err();
    assert!(
        matches!(err, Error::InvalidArgument(ref m) if m.contains("colour")),
        "{err}"
    );
    let err = segment_mesh(&v, &f, Some(&uniform[..3]), &params).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument(_)), "{err}");
}

#[test]
fn bad_meshes_are_rejected() {
    let v = vec![[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let p = SegmentParams::scannet();
    let err = segment_mesh(&v, &[[0, 1, 2], [0, 1, 3]], None, &p).unwrap_err();
    match err {
        Error::InvalidArgument(m) => {
            assert!(m.contains("face 1") && m.contains("out of range"), "{m}")
        }
        e => panic!("wrong error {e}"),
    }
    let err = segment_mesh(&[], &[], None, &p).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument(ref m) if m.contains("no vertices")));
    let err = segment_mesh(&v, &[], None, &p).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument(ref m) if m.contains("no faces")));
    let nan = vec![[0.0f32, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let err = segment_mesh(&nan, &[[0, 1, 2]], None, &p).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument(ref m) if m.contains("point 1")));
    let err = segment_points(&[], None, None, 10, &p).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument(_)));
    let err = segment_points(&v, None, None, 0, &p).unwrap_err();
    assert!(matches!(err, Error::InvalidArgument(ref m) if m.contains("knn")));
}

#[test]
fn degenerate_faces_do_not_poison_segments() {
    // A square of two triangles plus a zero-area face repeating vertex 0.
    let v = vec![
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let f = vec![[0u32, 1, 2], [0, 2, 3], [0, 0, 1]];
    let p = SegmentParams {
        k_thresh: 0.01,
        seg_min_verts: 1,
        weight: EdgeWeight::Scannet,
    };
    let ids = segment_mesh(&v, &f, None, &p).unwrap();
    assert_eq!(segments(&ids), 1);
}

#[test]
fn voxel_collapse_uses_first_point_of_absolute_voxels() {
    let xyz = [
        [0.001f32, 0.001, 0.001],  // voxel (0,0,0)
        [0.019, 0.019, 0.019],     // voxel (0,0,0)
        [0.021, 0.001, 0.001],     // voxel (1,0,0): close to point 1 but across the grid line
        [-0.001, 0.001, 0.001],    // voxel (-1,0,0): floor, not truncation
        [0.039, 0.0199, 0.0],      // voxel (1,0,0)
        [-0.019, 0.0, 0.0],        // voxel (-1,0,0)
        [100.001, -50.001, 3.005], // far away, alone
    ];
    let labels = [5u32, 6, 7, 8, 9, 10, 11];
    let out = voxel_collapse(&xyz, &labels, 0.02).unwrap();
    assert_eq!(out, vec![5, 5, 7, 8, 7, 8, 11]);
    let (re, k) = relabel_consecutive(&out);
    assert_eq!((re, k), (vec![0, 0, 1, 2, 1, 2, 3], 4));
    assert!(voxel_collapse(&xyz, &labels[..3], 0.02).is_err());
    assert!(voxel_collapse(&xyz, &labels, 0.0).is_err());
    assert!(voxel_collapse(&xyz, &labels, f64::NAN).is_err());
}

/// A 1.2 m × 1.2 m floor sampled every 2 cm with ±1 mm height noise, and a noise-free 0.4 m
/// cube standing on it (top and four sides, 2 cm sampling; PCA normals blur its edges into
/// bands of tilted normals, which become their own segments). Returns points and a part tag: 0 floor, 1 top, 2 side.
fn plane_and_box() -> (Vec<[f32; 3]>, Vec<u8>) {
    let mut pts = Vec::new();
    let mut tag = Vec::new();
    let noise = |i: u32, j: u32| (((i * 7919 + j * 104729) % 21) as f32 - 10.0) * 1e-4;
    for i in 0..60 {
        for j in 0..60 {
            let (x, y) = (i as f32 * 0.02, j as f32 * 0.02);
            if (0.4..=0.8).contains(&x) && (0.4..=0.8).contains(&y) {
                continue; // under the box
            }
            pts.push([x, y, noise(i, j)]);
            tag.push(0);
        }
    }
    for i in 0..=20 {
        for j in 0..=20 {
            let (a, b) = (0.4 + i as f32 * 0.02, 0.4 + j as f32 * 0.02);
            pts.push([a, b, 0.4]);
            tag.push(1);
        }
    }
    for i in 0..=20 {
        for k in 1..20 {
            let (a, z) = (0.4 + i as f32 * 0.02, k as f32 * 0.02);
            for p in [[a, 0.4, z], [a, 0.8, z], [0.4, a, z], [0.8, a, z]] {
                pts.push(p);
                tag.push(2);
            }
        }
    }
    (pts, tag)
}

#[test]
fn point_cloud_variant_separates_floor_and_box() {
    let (pts, tag) = plane_and_box();
    let params = SegmentParams::scannet();
    let ids = segment_points(&pts, None, None, 10, &params).unwrap();
    assert_eq!(ids.len(), pts.len());
    let (lab, k) = relabel_consecutive(&ids);
    assert!((3..=40).contains(&k), "{k} segments");
    // Each part's majority segment, and the segments' purity with respect to floor / top.
    let mut count = vec![[0usize; 3]; k];
    for (l, &t) in lab.iter().zip(&tag) {
        count[*l as usize][t as usize] += 1;
    }
    let majority = |t: usize| (0..k).max_by_key(|&s| count[s][t]).unwrap();
    let (floor, top) = (majority(0), majority(1));
    assert_ne!(floor, top, "floor and box top share a segment");
    assert!(count[floor][0] * 2 > tag.iter().filter(|&&t| t == 0).count());
    assert!(count[top][1] * 2 > tag.iter().filter(|&&t| t == 1).count());
    for (s, c) in count.iter().enumerate() {
        let total: usize = c.iter().sum();
        assert!(
            total >= params.seg_min_verts as usize,
            "segment {s} has {total} points"
        );
        assert!(
            c[0].min(c[1]) * 10 <= total,
            "segment {s} mixes floor and box top: {c:?}"
        );
    }
    // Given normals are used as they are: the analytic ones give the same structure.
    let normals: Vec<[f32; 3]> = pts
        .iter()
        .zip(&tag)
        .map(|(p, &t)| match t {
            0 | 1 => [0.0, 0.0, 1.0],
            _ if p[1] == 0.4 => [0.0, -1.0, 0.0],
            _ if p[1] == 0.8 => [0.0, 1.0, 0.0],
            _ if p[0] == 0.4 => [-1.0, 0.0, 0.0],
            _ => [1.0, 0.0, 0.0],
        })
        .collect();
    let given = segment_points(&pts, Some(&normals), None, 10, &params).unwrap();
    let (glab, _) = relabel_consecutive(&given);
    let first_floor = tag.iter().position(|&t| t == 0).unwrap();
    let first_top = tag.iter().position(|&t| t == 1).unwrap();
    assert_ne!(glab[first_floor], glab[first_top]);
    // Deterministic.
    assert_eq!(segment_points(&pts, None, None, 10, &params).unwrap(), ids);
    // FoundObj weight on the point cloud needs colours too.
    assert!(segment_points(&pts, None, None, 10, &SegmentParams::foundobj()).is_err());
}

#[test]
fn segs_json_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene0000_00.segs.json");
    let ids = vec![0u32, 0, 2, 2, 2, 5, 4_000_000_000];
    write_segs_json(&path, 0.01, 20, "scene0000_00", &ids).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text,
        r#"{"params":{"kThresh":0.01,"segMinVerts":20},"sceneId":"scene0000_00","segIndices":[0,0,2,2,2,5,4000000000]}"#
    );
    assert_eq!(read_segs_json(&path).unwrap(), ids);

    // ScanNet's own layout (leading '/' in sceneId) reads too.
    let scannet = dir.path().join("scannet.segs.json");
    std::fs::write(
        &scannet,
        r#"{"params":{"kThresh":0.01,"segMinVerts":20},"sceneId":"/scene0000_00_vh_clean_2","segIndices":[3,3,7]}"#,
    )
    .unwrap();
    assert_eq!(read_segs_json(&scannet).unwrap(), vec![3, 3, 7]);

    let bad = dir.path().join("bad.segs.json");
    std::fs::write(&bad, r#"{"params":{},"sceneId":"x"}"#).unwrap();
    let err = read_segs_json(&bad).unwrap_err().to_string();
    assert!(
        err.contains("bad.segs.json") && err.contains("segIndices"),
        "{err}"
    );
    std::fs::write(&bad, r#"{"segIndices":[1,-2]}"#).unwrap();
    let err = read_segs_json(&bad).unwrap_err().to_string();
    assert!(err.contains("segIndices[1]"), "{err}");
    std::fs::write(&bad, "{").unwrap();
    assert!(read_segs_json(&bad).is_err());
    assert!(read_segs_json(&dir.path().join("missing.json")).is_err());
}
