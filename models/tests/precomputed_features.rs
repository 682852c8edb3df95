//! The `precomputed` extractor: maps written as `FRAMES/<scene>/features/<frame>.npy` project
//! exactly as the same maps computed in memory do, and a missing, wrong-shaped or non-finite
//! map is refused with the frame named.

#[path = "support/rgbd_scene.rs"]
mod rgbd_scene;

use foundobj_core::features::SceneFrames;
use foundobj_core::npy::write_f32;
use foundobj_models::extractor::{Extractor, precomputed_map_path};
use foundobj_models::feature_projection::{ProjectOptions, project_scene};
use tch::Device;

#[test]
fn precomputed_maps_project_as_the_same_maps_in_memory_and_bad_maps_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let s = rgbd_scene::build(0.02, (80, 60));
    let root = dir.path().join("frames");
    rgbd_scene::write_frames(&root, &s);
    let frames = SceneFrames::locate(&root, &s.scene.name, None)
        .unwrap()
        .expect("frames written");
    // The maps: the rgb extractor's, computed in memory and written as [C, h, w] float32.
    let rgb = Extractor::rgb(4, Device::Cpu).unwrap();
    std::fs::create_dir_all(root.join(&s.scene.name).join("features")).unwrap();
    for (f, (_, _, rendered)) in frames.frames.iter().zip(&s.frames) {
        let map = rgb.extract(&[&rendered.color]).unwrap().squeeze_dim(0);
        let shape: Vec<u64> = map.size().iter().map(|&d| d as u64).collect();
        let data = Vec::<f32>::try_from(&map.contiguous().view([-1])).unwrap();
        write_f32(&precomputed_map_path(f), &shape, &data).unwrap();
    }
    let options = ProjectOptions {
        batch_size: 2,
        point_features: true,
        ..ProjectOptions::default()
    };
    let pre = Extractor::precomputed(&root, Device::Cpu).unwrap();
    assert_eq!(pre.feature_dim(), rgb.feature_dim());
    let a = project_scene(&s.scene, &frames, &pre, &options, &|_| {}).unwrap();
    let b = project_scene(&s.scene, &frames, &rgb, &options, &|_| {}).unwrap();
    assert_eq!(a, b, "the precomputed maps project exactly as in memory");
    assert!(a.sp_observed_points.iter().any(|&n| n > 0));

    let err = |frames: &SceneFrames| {
        project_scene(&s.scene, frames, &pre, &options, &|_| {})
            .unwrap_err()
            .to_string()
    };
    let victim = &frames.frames[1];
    let path = precomputed_map_path(victim);
    let good = std::fs::read(&path).unwrap();

    write_f32(&path, &[6, 15], &vec![0.5; 90]).unwrap();
    let e = err(&frames);
    assert!(
        e.contains(&format!("frame {}", victim.stem)) && e.contains("expected [C, h, w]"),
        "{e}"
    );

    let mut nan = vec![0.25f32; 6 * 15 * 20];
    nan[20 * 15 + 3] = f32::NAN;
    write_f32(&path, &[6, 15, 20], &nan).unwrap();
    let e = err(&frames);
    assert!(
        e.contains(&format!("frame {}", victim.stem)) && e.contains("not finite"),
        "{e}"
    );

    write_f32(&path, &[5, 15, 20], &vec![0.5; 5 * 15 * 20]).unwrap();
    let e = err(&frames);
    assert!(e.contains("5 channels") && e.contains(&victim.stem), "{e}");

    std::fs::remove_file(&path).unwrap();
    let e = err(&frames);
    assert!(
        e.contains(&format!("frame {}", victim.stem)) && e.contains("no precomputed feature map"),
        "{e}"
    );

    std::fs::write(&path, good).unwrap();
    assert_eq!(
        project_scene(&s.scene, &frames, &pre, &options, &|_| {}).unwrap(),
        a
    );

    let empty = tempfile::tempdir().unwrap();
    let e = Extractor::precomputed(empty.path(), Device::Cpu)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no feature map under"), "{e}");
}
