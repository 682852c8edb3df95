//! Frame folders: both layouts, ScanNet's axis alignment applied to poses, invalid poses, and
//! the errors for missing or wrong files.

use std::path::Path;

use foundobj_core::features::image_io::{
    ColorImage, DepthImage, read_depth, write_color, write_depth,
};
use foundobj_core::features::{FramesLayout, Intrinsics, SceneFrames};

const IDENTITY: &str = "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";

fn write_frame(dir: &Path, stem: &str, size: (u32, u32), pose: &str) {
    for sub in ["color", "depth", "pose"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    let color = ColorImage {
        width: size.0,
        height: size.1,
        data: vec![128; (size.0 * size.1 * 3) as usize],
    };
    write_color(&dir.join("color").join(format!("{stem}.jpg")), &color).unwrap();
    let depth = DepthImage {
        width: size.0,
        height: size.1,
        data: vec![1.5; (size.0 * size.1) as usize],
    };
    write_depth(
        &dir.join("depth").join(format!("{stem}.png")),
        &depth,
        1000.0,
    )
    .unwrap();
    std::fs::write(dir.join("pose").join(format!("{stem}.txt")), pose).unwrap();
}

#[test]
fn openscene_layout_sorts_frames_and_defaults_to_scannet_camera() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("scene0001_00");
    for stem in ["20", "0", "100"] {
        write_frame(&dir, stem, (32, 24), IDENTITY);
    }
    assert!(
        SceneFrames::locate(root.path(), "scene0002_00", None)
            .unwrap()
            .is_none()
    );
    let frames = SceneFrames::locate(root.path(), "scene0001_00", None)
        .unwrap()
        .unwrap();
    assert_eq!(frames.layout, FramesLayout::OpenScene);
    let stems: Vec<&str> = frames.frames.iter().map(|f| f.stem.as_str()).collect();
    assert_eq!(stems, ["0", "20", "100"]);
    let (color, depth) = frames.intrinsics((320, 240), (320, 240)).unwrap();
    assert_eq!(color, depth);
    assert_eq!(
        color,
        Intrinsics::SCANNET_DEPTH_640X480.rescaled((640, 480), (320, 240))
    );
    let d = read_depth(&frames.frames[0].depth, 1000.0).unwrap();
    assert_eq!(d.at(3, 4), 1.5);

    // A shared intrinsics.txt needs equally sized colour and depth.
    std::fs::write(
        root.path().join("intrinsics.txt"),
        "100 0 15.5\n0 100 11.5\n0 0 1\n",
    )
    .unwrap();
    let frames = SceneFrames::locate(root.path(), "scene0001_00", None)
        .unwrap()
        .unwrap();
    assert_eq!(frames.intrinsics((32, 24), (32, 24)).unwrap().0.fx, 100.0);
    let err = frames
        .intrinsics((64, 48), (32, 24))
        .unwrap_err()
        .to_string();
    assert!(err.contains("one intrinsics.txt"), "{err}");
}

#[test]
fn scannet_layout_reads_both_cameras_and_aligns_poses() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("scene0003_00");
    write_frame(&dir, "0", (32, 24), "1 0 0 1\n0 1 0 2\n0 0 1 3\n0 0 0 1\n");
    write_frame(&dir, "1", (32, 24), &"-inf -inf -inf -inf\n".repeat(4));
    std::fs::create_dir_all(dir.join("intrinsic")).unwrap();
    std::fs::write(
        dir.join("intrinsic").join("intrinsic_color.txt"),
        "1170 0 648 0\n0 1170 484 0\n0 0 1 0\n0 0 0 1\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("intrinsic").join("intrinsic_depth.txt"),
        "577 0 319.5 0\n0 577 239.5 0\n0 0 1 0\n0 0 0 1\n",
    )
    .unwrap();
    // The importer's axis alignment, from the scan's metadata in a separate scans folder.
    let scans = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(scans.path().join("scene0003_00")).unwrap();
    std::fs::write(
        scans.path().join("scene0003_00").join("scene0003_00.txt"),
        "axisAlignment = 1 0 0 10 0 1 0 20 0 0 1 30 0 0 0 1\n",
    )
    .unwrap();
    let frames = SceneFrames::locate(root.path(), "scene0003_00", Some(scans.path()))
        .unwrap()
        .unwrap();
    assert_eq!(frames.layout, FramesLayout::ScanNet);
    let (color, depth) = frames.intrinsics((1296, 968), (640, 480)).unwrap();
    assert_eq!((color.fx, color.cx), (1170.0, 648.0));
    assert_eq!((depth.fx, depth.cx, depth.cy), (577.0, 319.5, 239.5));
    let pose = frames.pose(&frames.frames[0]).unwrap().unwrap();
    assert_eq!(
        (pose.0[(0, 3)], pose.0[(1, 3)], pose.0[(2, 3)]),
        (11.0, 22.0, 33.0)
    );
    assert!(frames.pose(&frames.frames[1]).unwrap().is_none());
}

#[test]
fn bad_frames_are_errors_that_name_the_file() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("scene0004_00");
    write_frame(&dir, "0", (16, 12), IDENTITY);
    std::fs::remove_file(dir.join("pose").join("0.txt")).unwrap();
    let err = SceneFrames::locate(root.path(), "scene0004_00", None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("0.txt") && err.contains("missing"), "{err}");

    // An 8-bit depth image has lost its precision: refused.
    let eight = dir.join("depth").join("0.png");
    write_color(
        &eight,
        &ColorImage {
            width: 4,
            height: 4,
            data: vec![9; 48],
        },
    )
    .unwrap();
    let err = read_depth(&eight, 1000.0).unwrap_err().to_string();
    assert!(err.contains("16-bit") && err.contains("0.png"), "{err}");

    std::fs::remove_dir_all(dir.join("pose")).unwrap();
    let err = SceneFrames::locate(root.path(), "scene0004_00", None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no pose/ folder"), "{err}");
}
