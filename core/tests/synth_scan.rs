//! The scan simulator: a room scanned along a hand-held path and fused is one surface with the
//! furniture melted into it, its superpoints straddle objects as a real scan's do, the frames
//! are written in the layout the feature projection reads, and a seed gives the same scan.

use std::collections::HashMap;

use foundobj_core::features::SceneFrames;
use foundobj_core::prepare::{PrepareConfig, prepare_scene};
use foundobj_core::synth::scan::{ScanParams, ScannedRoom, scan_room, write_frames};
use foundobj_core::synth::{FeatureParams, RoomParams};

fn small_room() -> RoomParams {
    RoomParams {
        max_room_size: 3.5,
        min_objects: 4,
        max_objects: 7,
        ..RoomParams::scanned()
    }
}

fn scan(seed: u64, dim: usize, frames: usize) -> ScannedRoom {
    let params = ScanParams {
        frames,
        ..ScanParams::default()
    };
    let features = FeatureParams {
        dim,
        ..FeatureParams::scanned()
    };
    scan_room(seed, &small_room(), &params, &features).unwrap()
}

/// Connected components of the mesh (vertices joined by faces), as a root per vertex.
fn components(room: &ScannedRoom) -> Vec<u32> {
    let n = room.room.mesh.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for f in &room.room.mesh.faces {
        for k in 1..3 {
            let (a, b) = (find(&mut parent, f[0]), find(&mut parent, f[k]));
            parent[a.max(b) as usize] = a.min(b);
        }
    }
    (0..n as u32).map(|v| find(&mut parent, v)).collect()
}

#[test]
fn a_scanned_room_is_one_fused_surface_with_straddling_superpoints() {
    let s = scan(3, 0, 60);
    let room = &s.room;
    let n = room.mesh.len();
    assert!(n > 20_000, "{n} vertices");
    assert!(s.frames_fused >= 50 && s.frames.len() == s.frames_fused.div_ceil(2));
    // The shell and the furniture standing on it or against it are one component.
    let roots = components(&s);
    let mut size: HashMap<u32, usize> = HashMap::new();
    for &r in &roots {
        *size.entry(r).or_insert(0) += 1;
    }
    let (&main, &main_size) = size.iter().max_by_key(|e| *e.1).unwrap();
    assert!(
        main_size as f64 >= 0.9 * n as f64,
        "the largest component holds {main_size} of {n} vertices"
    );
    let mut per_instance: HashMap<u32, (usize, usize)> = HashMap::new();
    for (v, &i) in room.instance.iter().enumerate() {
        let e = per_instance.entry(i).or_insert((0, 0));
        e.0 += 1;
        if roots[v] == main {
            e.1 += 1;
        }
    }
    let floor = per_instance[&0];
    assert!(floor.1 as f64 > 0.95 * floor.0 as f64, "floor {floor:?}");
    let fused: Vec<u32> = room
        .objects
        .iter()
        .filter(|o| !o.is_structural())
        .filter(|o| {
            per_instance
                .get(&o.instance)
                .is_some_and(|&(all, in_main)| all >= 100 && in_main as f64 > 0.5 * all as f64)
        })
        .map(|o| o.instance)
        .collect();
    assert!(
        fused.len() >= 3,
        "furniture fused with the shell: {fused:?}"
    );

    // Superpoints computed on the fused mesh cross object borders.
    let prepared = prepare_scene("scan", &room.mesh, None, &PrepareConfig::default()).unwrap();
    let scene = prepared.scene;
    let k = scene.num_superpoints();
    let mut hist: Vec<HashMap<u32, usize>> = vec![HashMap::new(); k];
    for (p, &sp) in scene.superpoint.iter().enumerate() {
        *hist[sp as usize].entry(room.instance[p]).or_insert(0) += 1;
    }
    let straddling = hist
        .iter()
        .filter(|h| {
            let total: usize = h.values().sum();
            let mut c: Vec<usize> = h.values().copied().collect();
            c.sort_unstable_by(|a, b| b.cmp(a));
            c.len() >= 2 && c[1] as f64 >= 0.1 * total as f64
        })
        .count();
    assert!(k >= 100, "{k} superpoints");
    assert!(
        straddling as f64 >= 0.02 * k as f64,
        "{straddling} of {k} superpoints straddle two instances"
    );
}

#[test]
fn a_scan_is_deterministic_and_its_frames_are_readable() {
    let a = scan(5, 8, 24);
    let b = scan(5, 8, 24);
    assert!(a == b, "the same seed gives the same scan");
    let c = scan(6, 8, 24);
    assert!(a.room.mesh != c.room.mesh);

    // Holes: some pixels have no depth (grazing angles, dark or specular surfaces, range).
    let missing = a
        .frames
        .iter()
        .map(|f| f.depth.data.iter().filter(|&&d| d == 0.0).count())
        .sum::<usize>();
    assert!(missing > 0);

    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("scene0000_00");
    let bytes = write_frames(&scene_dir, &a).unwrap();
    assert!(bytes > 0);
    let frames = SceneFrames::locate(dir.path(), "scene0000_00", None)
        .unwrap()
        .expect("the frames are found");
    assert_eq!(frames.frames.len(), a.frames.len());
    let (color_k, depth_k) = frames.intrinsics((320, 240), (320, 240)).unwrap();
    assert_eq!(color_k, a.intrinsics);
    assert_eq!(depth_k, a.intrinsics);
    let f0 = &frames.frames[0];
    let pose = frames.pose(f0).unwrap().unwrap();
    assert!((pose.0 - a.frames[0].pose.0).abs().max() < 1e-6);
    let depth = foundobj_core::features::image_io::read_depth(&f0.depth, 1000.0).unwrap();
    let worst = depth
        .data
        .iter()
        .zip(&a.frames[0].depth.data)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 0.0005 + 1e-6, "millimetre depth, off by {worst}");
    let map =
        foundobj_core::npy::read_f32(&scene_dir.join("features").join(format!("{}.npy", f0.stem)))
            .unwrap();
    assert_eq!(map.shape, vec![8, 60, 80]);
    assert_eq!(map.data, a.frames[0].features);
}
