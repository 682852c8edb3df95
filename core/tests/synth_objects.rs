//! Synthetic centre-field samples: the ray caster, determinism, the five kinds and their
//! targets, and the on-disk round trip.

use foundobj_core::Mesh;
use foundobj_core::synth::objects::raycast::{Camera, RayCaster};
use foundobj_core::synth::objects::{
    ObjectDataParams, SampleKind, generate_object_samples, list_samples, read_sample, write_sample,
};

#[test]
fn ray_caster_finds_the_closest_triangle() {
    // Two parallel squares at x = 1 (owner 7) and x = 2 (owner 9), seen from the origin.
    let sq = |x: f32| {
        [
            [[x, -1.0, -1.0], [x, 1.0, -1.0], [x, 1.0, 1.0]],
            [[x, -1.0, -1.0], [x, 1.0, 1.0], [x, -1.0, 1.0]],
        ]
    };
    let mut tris = sq(2.0).to_vec();
    tris.extend(sq(1.0));
    let rc = RayCaster::new(tris, vec![9, 9, 7, 7]);
    let hit = rc.cast([0.0; 3], [1.0, 0.0, 0.0]).unwrap();
    assert_eq!(hit.owner, 7);
    assert!((hit.t - 1.0).abs() < 1e-6);
    assert!(rc.cast([0.0; 3], [-1.0, 0.0, 0.0]).is_none());
    let cam = Camera {
        eye: [0.0; 3],
        target: [1.0, 0.0, 0.0],
        fov: 60f32.to_radians(),
        size: 16,
    };
    let scan = cam.scan(&rc);
    assert_eq!(
        scan.len(),
        256,
        "the near square fills a 60° view at distance 1"
    );
    assert!(
        scan.iter()
            .all(|(p, o, _)| *o == 7 && (p[0] - 1.0).abs() < 1e-5)
    );
}

#[test]
fn samples_are_deterministic_and_have_consistent_targets() {
    let params = ObjectDataParams::default();
    let mut kinds = std::collections::BTreeSet::new();
    for seed in 0..5u64 {
        let a = generate_object_samples(seed, &params, &[]);
        let b = generate_object_samples(seed, &params, &[]);
        assert_eq!(a, b, "seed {seed} is not deterministic");
        for s in &a {
            kinds.insert(s.kind);
            assert!(s.points.len() >= params.min_points);
            assert_eq!(s.points.len(), s.labels.len());
            let fg = s.labels.iter().filter(|&&l| l > 0).count();
            // The visible-overlap rule of REFERENCE §3.5 that separates the kinds (a box or
            // multi crop may cut voxels at the object's bounding box, so it has no bound).
            let seen = s
                .main_overlap
                .expect("generated samples record the main overlap");
            assert!((0.0..=1.0).contains(&seen), "{:?} overlap {seen}", s.kind);
            match s.kind {
                SampleKind::Object => assert!(seen >= params.visible_overlap, "object {seen}"),
                SampleKind::Fragment | SampleKind::Crop => {
                    assert!(seen < params.visible_overlap, "{:?} overlap {seen}", s.kind)
                }
                SampleKind::Box | SampleKind::Multi => {}
            }
            match s.kind {
                SampleKind::Object => {
                    assert_eq!(fg, s.points.len(), "object samples are all object")
                }
                SampleKind::Box => assert!(fg > 0 && s.centres.len() == 1),
                SampleKind::Fragment | SampleKind::Crop => {
                    assert_eq!(fg, 0, "{:?} samples are non-object", s.kind)
                }
                SampleKind::Multi => {
                    let objects: std::collections::BTreeSet<u32> =
                        s.labels.iter().copied().filter(|&l| l > 0).collect();
                    assert!(objects.len() >= 2, "multi holds two or more objects");
                }
            }
            let t = s.targets();
            for ((p, l), t) in s.points.iter().zip(&s.labels).zip(&t) {
                if *l == 0 {
                    assert_eq!(*t, [0.0; 3]);
                } else {
                    let c = s.centres[*l as usize - 1];
                    assert!((0..3).all(|a| (p[a] - t[a] - c[a]).abs() < 1e-5));
                }
            }
        }
    }
    for k in [
        SampleKind::Object,
        SampleKind::Box,
        SampleKind::Fragment,
        SampleKind::Crop,
    ] {
        assert!(kinds.contains(&k), "no {k:?} sample in five scenes");
    }
}

#[test]
fn given_meshes_become_main_objects_and_samples_round_trip() {
    // A unit cube mesh, always used as the main object.
    let v = |x: f32, y: f32, z: f32| [x, y, z];
    let vertices = vec![
        v(0., 0., 0.),
        v(1., 0., 0.),
        v(1., 1., 0.),
        v(0., 1., 0.),
        v(0., 0., 1.),
        v(1., 0., 1.),
        v(1., 1., 1.),
        v(0., 1., 1.),
    ];
    let faces = vec![
        [0, 2, 1],
        [0, 3, 2],
        [4, 5, 6],
        [4, 6, 7],
        [0, 1, 5],
        [0, 5, 4],
        [2, 3, 7],
        [2, 7, 6],
        [1, 2, 6],
        [1, 6, 5],
        [0, 4, 7],
        [0, 7, 3],
    ];
    let cube = Mesh {
        vertices,
        faces,
        ..Mesh::default()
    };
    let params = ObjectDataParams {
        mesh_probability: 1.0,
        ..ObjectDataParams::default()
    };
    let samples = generate_object_samples(3, &params, &[("cube".into(), cube)]);
    assert!(!samples.is_empty());
    assert!(samples.iter().all(|s| s.class == "cube"));
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("000000");
    for s in &samples {
        write_sample(&scene, s).unwrap();
    }
    // A PLY without its labels is not listed.
    std::fs::write(dir.path().join("000000/stray.ply"), b"ply").unwrap();
    let files = list_samples(dir.path()).unwrap();
    assert_eq!(files.len(), samples.len());
    for f in files {
        let back = read_sample(&f).unwrap();
        let orig = samples.iter().find(|s| s.kind == back.kind).unwrap();
        assert_eq!(&back, orig);
    }
    // Labels written before the main overlap was recorded still read, without it.
    let json = scene.join("object.json");
    let orig = samples
        .iter()
        .find(|s| s.kind == SampleKind::Object)
        .unwrap();
    let mut old: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(old["main_overlap"].is_number());
    old.as_object_mut().unwrap().remove("main_overlap");
    std::fs::write(&json, old.to_string()).unwrap();
    let back = read_sample(&scene.join("object.ply")).unwrap();
    assert_eq!(back.main_overlap, None);
    assert_eq!(back.labels, orig.labels);
    // Labels that do not match the points are refused.
    std::fs::write(
        &json,
        r#"{"kind":"object","class":"x","labels":[1],"centres":[[0,0,0]]}"#,
    )
    .unwrap();
    assert!(read_sample(&scene.join("object.ply")).is_err());
}
