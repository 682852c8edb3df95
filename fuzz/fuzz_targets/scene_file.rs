//! The scene-file decoder on arbitrary bytes: never panics; a scene it accepts passes its own
//! validation and survives a write and read unchanged.
#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use foundobj_core::scene_file::{read_scene, read_scene_bytes, write_scene};
use libfuzzer_sys::fuzz_target;

/// The round trip's file, removed after every input (nothing is left behind).
fn scratch() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        std::env::temp_dir().join(format!(
            "foundobj-fuzz-scene-{}.safetensors",
            std::process::id()
        ))
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(scene) = read_scene_bytes(data, Path::new("fuzz.safetensors")) else {
        return;
    };
    scene
        .validate(Path::new("fuzz.safetensors"))
        .expect("an accepted scene is valid");
    let path = scratch();
    write_scene(path, &scene).expect("an accepted scene can be written");
    let back = read_scene(path).expect("a written scene reads back");
    std::fs::remove_file(path).expect("the scratch file is removed");
    assert!(
        format!("{scene:?}") == format!("{back:?}"),
        "write and read changed the scene"
    );
});
