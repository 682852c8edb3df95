//! Synthetic rooms and simulated superpoint features (core/src/synth).

use std::collections::{BTreeSet, HashMap};
use std::sync::OnceLock;

use foundobj_core::Error;
use foundobj_core::synth::{
    FeatureParams, RoomParams, SynthObject, SynthRoom, generate_room, simulate_sp_features,
};

/// Smaller rooms than the default (debug-build test time); the same generator.
fn small_params() -> RoomParams {
    RoomParams {
        min_points: 12_000,
        max_points: 36_000,
        ..RoomParams::default()
    }
}

const SEEDS: u64 = 8;

fn rooms() -> &'static [SynthRoom] {
    static ROOMS: OnceLock<Vec<SynthRoom>> = OnceLock::new();
    ROOMS.get_or_init(|| {
        (0..SEEDS)
            .map(|s| generate_room(s, &small_params()).expect("room"))
            .collect()
    })
}

const FLAT: [&str; 4] = ["picture", "window", "door", "curtain"];
const EVALUATED: [u32; 18] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 24, 28, 33, 34, 36, 39,
];

fn counts(room: &SynthRoom) -> Vec<usize> {
    let mut c = vec![0usize; room.objects.len()];
    for &i in &room.instance {
        c[i as usize] += 1;
    }
    c
}

/// Room extents from the floor's bounding box.
fn floor_box(room: &SynthRoom) -> &SynthObject {
    room.objects.iter().find(|o| o.nyu40 == 2).expect("a floor")
}

/// Gap between two boxes (0 when they overlap), the largest per-axis separation.
fn gap(a: &SynthObject, b: &SynthObject) -> f32 {
    (0..3)
        .map(|k| (a.bbox_min[k] - b.bbox_max[k]).max(b.bbox_min[k] - a.bbox_max[k]))
        .fold(0.0f32, f32::max)
}

#[test]
fn deterministic_per_seed() {
    let p = small_params();
    let a = generate_room(3, &p).unwrap();
    assert_eq!(&a, &rooms()[3], "same seed, same room");
    assert_ne!(
        a.mesh.vertices,
        rooms()[4].mesh.vertices,
        "different seeds differ"
    );
}

#[test]
fn mesh_is_valid_and_labelled() {
    for (s, room) in rooms().iter().enumerate() {
        let n = room.mesh.len();
        assert!(n > 0);
        assert_eq!(room.nyu40.len(), n, "seed {s}: nyu40 per vertex");
        assert_eq!(room.instance.len(), n, "seed {s}: instance per vertex");
        assert_eq!(
            room.mesh.colors.as_ref().map(Vec::len),
            Some(n),
            "seed {s}: colours"
        );
        assert!(
            room.mesh.vertices.iter().flatten().all(|c| c.is_finite()),
            "seed {s}: NaN"
        );
        let mut referenced = vec![false; n];
        for f in &room.mesh.faces {
            assert!(
                f.iter().all(|&v| (v as usize) < n),
                "seed {s}: bad face {f:?}"
            );
            assert!(
                f[0] != f[1] && f[1] != f[2] && f[0] != f[2],
                "seed {s}: degenerate face"
            );
            for &v in f {
                referenced[v as usize] = true;
            }
        }
        assert!(
            referenced.iter().all(|&r| r),
            "seed {s}: unreferenced vertex"
        );
        // Grids: about two triangles per vertex (a point cloud or a triangle soup would not be).
        assert!(
            room.mesh.faces.len() as f64 > 1.6 * n as f64,
            "seed {s}: {} faces for {n} vertices",
            room.mesh.faces.len()
        );
        for (i, o) in room.objects.iter().enumerate() {
            assert_eq!(o.instance as usize, i, "seed {s}: instance index");
        }
        for (v, (&c, &i)) in room.nyu40.iter().zip(&room.instance).enumerate() {
            assert!(
                (i as usize) < room.objects.len(),
                "seed {s}: vertex {v} instance"
            );
            assert_eq!(
                c, room.objects[i as usize].nyu40,
                "seed {s}: vertex {v} class"
            );
        }
        let classes: BTreeSet<u32> = room.objects.iter().map(|o| o.nyu40).collect();
        assert!(
            classes.contains(&1) && classes.contains(&2),
            "seed {s}: walls and floor"
        );
        assert_eq!(room.objects.iter().filter(|o| o.nyu40 == 1).count(), 4);
        for o in room.furniture() {
            assert!(EVALUATED.contains(&o.nyu40), "seed {s}: class {}", o.nyu40);
        }
        let floor = floor_box(room);
        assert!(floor.bbox_min[2].abs() < 0.02 && floor.bbox_max[2].abs() < 0.02);
    }
}

#[test]
fn vertex_and_object_counts() {
    let p = small_params();
    for (s, room) in rooms().iter().enumerate() {
        let n = room.mesh.len();
        assert!(
            (p.min_points..=p.max_points).contains(&n),
            "seed {s}: {n} vertices"
        );
        let furniture = room.furniture().count();
        assert!(
            (4..=15).contains(&furniture),
            "seed {s}: {furniture} objects"
        );
        let c = counts(room);
        for o in room.furniture() {
            assert!(
                c[o.instance as usize] >= 100,
                "seed {s}: {} has {} vertices",
                o.class_name,
                c[o.instance as usize]
            );
        }
    }
}

#[test]
fn default_params_hit_the_default_range() {
    let p = RoomParams::default();
    let room = generate_room(11, &p).unwrap();
    let n = room.mesh.len();
    assert!((20_000..=150_000).contains(&n), "{n} vertices");
    let c = counts(&room);
    assert!(room.furniture().all(|o| c[o.instance as usize] >= 100));
}

#[test]
fn classes_vary_across_rooms() {
    let classes: BTreeSet<u32> = rooms()
        .iter()
        .flat_map(|r| r.furniture().map(|o| o.nyu40))
        .collect();
    assert!(
        classes.len() >= 6,
        "classes over {SEEDS} rooms: {classes:?}"
    );
}

#[test]
fn most_rooms_have_touching_same_class_objects() {
    let with_group = rooms()
        .iter()
        .filter(|room| {
            let f: Vec<&SynthObject> = room.furniture().collect();
            f.iter().enumerate().any(|(i, a)| {
                f[i + 1..]
                    .iter()
                    .any(|b| a.nyu40 == b.nyu40 && gap(a, b) <= 0.02)
            })
        })
        .count();
    assert!(
        with_group * 10 >= rooms().len() * 7,
        "{with_group} of {} rooms have touching same-class objects",
        rooms().len()
    );
}

#[test]
fn every_room_has_a_flat_object_on_a_wall() {
    for (s, room) in rooms().iter().enumerate() {
        let fl = floor_box(room);
        let near_wall = room.furniture().any(|o| {
            FLAT.contains(&o.class_name)
                && [
                    o.bbox_min[0] - fl.bbox_min[0],
                    fl.bbox_max[0] - o.bbox_max[0],
                    o.bbox_min[1] - fl.bbox_min[1],
                    fl.bbox_max[1] - o.bbox_max[1],
                ]
                .iter()
                .any(|&d| d < 0.05)
        });
        assert!(near_wall, "seed {s}: no flat object within 5 cm of a wall");
    }
}

#[test]
fn objects_stand_on_the_floor_and_contact_faces_are_hidden() {
    let hung = ["picture", "window", "curtain", "shower curtain"];
    for (s, room) in rooms().iter().enumerate() {
        for o in room.furniture() {
            if !hung.contains(&o.class_name) {
                assert!(o.bbox_min[2] < 0.03, "seed {s}: {} floats", o.class_name);
            }
            assert!(
                o.bbox_min[2] > -0.02,
                "seed {s}: {} below the floor",
                o.class_name
            );
        }
        // No furniture face looks down at the floor from within 2 cm: bottoms are unobserved.
        let v = &room.mesh.vertices;
        for f in &room.mesh.faces {
            let inst = room.instance[f[0] as usize] as usize;
            if room.objects[inst].nyu40 <= 2 || room.objects[inst].nyu40 == 22 {
                continue;
            }
            let [a, b, c] = f.map(|i| v[i as usize]);
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let nz = e1[0] * e2[1] - e1[1] * e2[0];
            let nlen = {
                let nx = e1[1] * e2[2] - e1[2] * e2[1];
                let ny = e1[2] * e2[0] - e1[0] * e2[2];
                (nx * nx + ny * ny + nz * nz).sqrt()
            };
            let zc = (a[2] + b[2] + c[2]) / 3.0;
            assert!(
                !(nz < -0.95 * nlen && zc < 0.02),
                "seed {s}: visible bottom face of {} at z {zc}",
                room.objects[inst].class_name
            );
        }
    }
}

#[test]
fn gt_values_encode_class_and_instance() {
    let room = &rooms()[0];
    let gt = room.gt_values();
    assert_eq!(gt.len(), room.mesh.len());
    for (v, &g) in gt.iter().enumerate() {
        assert_eq!(g / 1000, room.nyu40[v]);
        assert_eq!(g % 1000, room.instance[v] + 1);
    }
}

#[test]
fn inconsistent_params_are_rejected() {
    let base = RoomParams::default();
    let bad = [
        RoomParams {
            min_points: 200_000,
            ..base.clone()
        },
        RoomParams {
            min_objects: 9,
            max_objects: 3,
            ..base.clone()
        },
        RoomParams {
            min_objects: 0,
            ..base.clone()
        },
        RoomParams {
            ceiling_probability: 1.5,
            ..base.clone()
        },
        RoomParams {
            noise_sigma: f32::NAN,
            ..base.clone()
        },
        RoomParams {
            min_room_size: 9.0,
            ..base.clone()
        },
    ];
    for p in bad {
        assert!(
            matches!(generate_room(0, &p), Err(Error::InvalidArgument(_))),
            "{p:?} accepted"
        );
    }
}

/// Superpoints = (instance, 0.6 m voxel) cells: pure, several per large object.
fn block_superpoints(room: &SynthRoom) -> (Vec<u32>, usize, Vec<u32>) {
    let mut ids: HashMap<(u32, i32, i32, i32), u32> = HashMap::new();
    let mut class = Vec::new();
    let sp = room
        .mesh
        .vertices
        .iter()
        .zip(&room.instance)
        .map(|(p, &i)| {
            let key = (
                i,
                (p[0] / 0.6).floor() as i32,
                (p[1] / 0.6).floor() as i32,
                (p[2] / 0.6).floor() as i32,
            );
            let next = ids.len() as u32;
            *ids.entry(key).or_insert_with(|| {
                class.push(room.objects[i as usize].nyu40);
                next
            })
        })
        .collect();
    (sp, ids.len(), class)
}

fn cos(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn features_are_similar_within_a_class_and_differ_between_classes() {
    let params = FeatureParams::default();
    let (mut within, mut within_hi, mut between, mut between_lo) = (0, 0, 0, 0);
    let (mut cross_inst, mut cross_inst_hi) = (0, 0);
    for room in &rooms()[..4] {
        let (sp, k, class) = block_superpoints(room);
        let owner: Vec<u32> = {
            let mut o = vec![0u32; k];
            for (&s, &i) in sp.iter().zip(&room.instance) {
                o[s as usize] = i;
            }
            o
        };
        let f = simulate_sp_features(room, &sp, k, &params, 7).unwrap();
        assert_eq!((f.rows, f.dim), (k, 32));
        for i in 0..k {
            let n = cos(f.row(i), f.row(i));
            assert!((n - 1.0).abs() < 1e-4, "row {i} norm² {n}");
            for j in i + 1..k {
                let c = cos(f.row(i), f.row(j));
                if class[i] == class[j] {
                    within += 1;
                    within_hi += usize::from(c > 0.8);
                    if owner[i] != owner[j] {
                        cross_inst += 1;
                        cross_inst_hi += usize::from(c > 0.8);
                    }
                } else {
                    between += 1;
                    between_lo += usize::from(c < 0.5);
                }
            }
        }
    }
    assert!(within > 100 && between > 100 && cross_inst > 20);
    assert!(
        within_hi as f64 >= 0.9 * within as f64,
        "same class: {within_hi}/{within} above 0.8"
    );
    assert!(
        cross_inst_hi as f64 >= 0.85 * cross_inst as f64,
        "same class, different instance: {cross_inst_hi}/{cross_inst} above 0.8"
    );
    assert!(
        between_lo as f64 >= 0.85 * between as f64,
        "different classes: {between_lo}/{between} below 0.5"
    );
}

/// Mean feature of the superpoints of one class.
fn class_mean(room: &SynthRoom, params: &FeatureParams, nyu40: u32, seed: u64) -> Option<Vec<f32>> {
    let (sp, k, class) = block_superpoints(room);
    let f = simulate_sp_features(room, &sp, k, params, seed).unwrap();
    let mut m = vec![0.0f32; f.dim];
    let mut any = false;
    for i in (0..k).filter(|&i| class[i] == nyu40) {
        m.iter_mut().zip(f.row(i)).for_each(|(a, b)| *a += b);
        any = true;
    }
    let n = cos(&m, &m).sqrt();
    any.then(|| m.iter().map(|x| x / n).collect())
}

#[test]
fn prototypes_are_shared_by_the_scenes_of_a_dataset() {
    let a = &rooms()[0];
    let b = &rooms()[1];
    let p = FeatureParams::default();
    // Walls are in every room.
    let wa = class_mean(a, &p, 1, 1).unwrap();
    let wb = class_mean(b, &p, 1, 2).unwrap();
    assert!(cos(&wa, &wb) > 0.8, "same dataset: {}", cos(&wa, &wb));
    let other = FeatureParams {
        class_seed: 99,
        ..p.clone()
    };
    let wc = class_mean(b, &other, 1, 2).unwrap();
    assert!(cos(&wa, &wc) < 0.6, "other dataset: {}", cos(&wa, &wc));
    // Deterministic.
    let (sp, k, _) = block_superpoints(a);
    let f1 = simulate_sp_features(a, &sp, k, &p, 5).unwrap();
    let f2 = simulate_sp_features(a, &sp, k, &p, 5).unwrap();
    let f3 = simulate_sp_features(a, &sp, k, &p, 6).unwrap();
    assert_eq!(f1, f2);
    assert_ne!(f1, f3);
}

#[test]
fn mixed_and_empty_superpoints() {
    let room = &rooms()[0];
    let floor = room.objects.iter().position(|o| o.nyu40 == 2).unwrap() as u32;
    let wall = room.objects.iter().position(|o| o.nyu40 == 1).unwrap() as u32;
    // 0: floor, 1: wall, 2: half floor half wall (by point count), 3: everything else,
    // 4: empty.
    let n_wall = room.instance.iter().filter(|&&i| i == wall).count();
    let mut seen_wall = 0;
    let mut seen_floor = 0;
    let sp: Vec<u32> = room
        .instance
        .iter()
        .map(|&i| {
            if i == floor {
                seen_floor += 1;
                if seen_floor <= n_wall / 2 { 2 } else { 0 }
            } else if i == wall {
                seen_wall += 1;
                if seen_wall <= n_wall / 2 { 2 } else { 1 }
            } else {
                3
            }
        })
        .collect();
    let p = FeatureParams {
        noise_sigma: 0.0,
        spatial_sigma: 0.0,
        bleed_weight: 0.0,
        ..FeatureParams::default()
    };
    let f = simulate_sp_features(room, &sp, 5, &p, 3).unwrap();
    let c_floor = cos(f.row(2), f.row(0));
    let c_wall = cos(f.row(2), f.row(1));
    let c_pure = cos(f.row(0), f.row(1));
    assert!(
        c_floor > c_pure + 0.1 && c_wall > c_pure + 0.1,
        "{c_floor} {c_wall} {c_pure}"
    );
    assert!(
        f.row(4).iter().all(|&x| x == 0.0),
        "empty superpoint has a zero row"
    );
}

#[test]
fn feature_arguments_are_checked() {
    let room = &rooms()[0];
    let n = room.mesh.len();
    let p = FeatureParams::default();
    let zeros = vec![0u32; n];
    assert!(simulate_sp_features(room, &zeros[..n - 1], 1, &p, 0).is_err());
    let mut out_of_range = zeros.clone();
    out_of_range[n / 2] = 4;
    assert!(matches!(
        simulate_sp_features(room, &out_of_range, 4, &p, 0),
        Err(Error::InvalidArgument(_))
    ));
    let bad = FeatureParams {
        dim: 0,
        ..p.clone()
    };
    assert!(simulate_sp_features(room, &zeros, 1, &bad, 0).is_err());
    let bad = FeatureParams {
        noise_sigma: -1.0,
        ..p
    };
    assert!(simulate_sp_features(room, &zeros, 1, &bad, 0).is_err());
}

#[test]
fn features_bleed_across_object_borders() {
    let room = &rooms()[0];
    // 0: furniture points within 4 cm of the floor (leg and base bottoms), 1: floor, 2: rest.
    let sp: Vec<u32> = room
        .mesh
        .vertices
        .iter()
        .zip(&room.instance)
        .map(|(p, &i)| {
            let o = &room.objects[i as usize];
            if o.nyu40 == 2 {
                1
            } else if !o.is_structural() && p[2] < 0.04 {
                0
            } else {
                2
            }
        })
        .collect();
    assert!(sp.contains(&0));
    let sharp = FeatureParams {
        noise_sigma: 0.0,
        spatial_sigma: 0.0,
        bleed_weight: 0.0,
        ..FeatureParams::default()
    };
    let blurred = FeatureParams {
        bleed_weight: 0.4,
        ..sharp.clone()
    };
    let a = simulate_sp_features(room, &sp, 3, &sharp, 1).unwrap();
    let b = simulate_sp_features(room, &sp, 3, &blurred, 1).unwrap();
    let (ca, cb) = (cos(a.row(0), a.row(1)), cos(b.row(0), b.row(1)));
    assert!(
        cb > ca + 0.1,
        "bleeding pulls object bottoms towards the floor: {ca} → {cb}"
    );
}
