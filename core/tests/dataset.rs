//! Dataset folders: create → write → open → load, and broken folders.

use std::collections::BTreeMap;
use std::path::Path;

use foundobj_core::dataset::{Dataset, DatasetManifest};
use foundobj_core::{Csr, Error, Features, Scene};

fn scene(name: &str, dim: Option<usize>) -> Scene {
    let k = 2;
    Scene {
        name: name.into(),
        xyz: vec![[0.0, 0.0, 0.0], [1.0, 0.5, 0.25], [2.0, -1.0, 0.0]],
        rgb: vec![[1, 2, 3], [4, 5, 6], [7, 8, 9]],
        normal: vec![[0.0, 0.0, 1.0]; 3],
        superpoint: vec![0, 1, 1],
        sp_feature: dim
            .map(|d| Features::new(k, d, (0..k * d).map(|v| v as f32).collect()).unwrap()),
        neighbours: Csr::from_rows(&[vec![1], vec![0]]),
        adjacency: Csr::from_rows(&[Vec::<u32>::new(), vec![]]),
        faces: None,
    }
}

fn manifest(dim: usize) -> DatasetManifest {
    DatasetManifest {
        name: "tiny".into(),
        feature_dim: dim,
        provenance: "core/tests/dataset.rs".into(),
        splits: BTreeMap::new(),
        without_features: vec![],
        synth_generator: None,
    }
}

fn invalid_argument(e: &Error, needle: &str) {
    assert!(
        matches!(e, Error::InvalidArgument(m) if m.contains(needle)),
        "expected InvalidArgument with {needle:?}, got {e}"
    );
}

/// A dataset with train = [a, b], val = [b, c]; c has no features.
fn build(root: &Path) -> Dataset {
    let mut ds = Dataset::create(root, manifest(4)).unwrap();
    ds.write_scene(&scene("a", Some(4))).unwrap();
    ds.write_scene(&scene("b", Some(4))).unwrap();
    // c has no features: refused until marked.
    let e = ds.write_scene(&scene("c", None)).unwrap_err();
    assert!(e.to_string().contains("without_features"), "{e}");
    ds.mark_without_features("c");
    ds.write_scene(&scene("c", None)).unwrap();
    ds.add_to_split("train", "a");
    ds.add_to_split("train", "b");
    ds.add_to_split("train", "b");
    ds.add_to_split("val", "c");
    ds.add_to_split("val", "b");
    ds.save_manifest().unwrap();
    ds
}

#[test]
fn create_write_open_load_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let built = build(&root);
    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.manifest(), built.manifest());
    assert_eq!(ds.root(), root);
    assert_eq!(ds.scene_names(), ["a", "b", "c"]);
    assert_eq!(ds.split("train").unwrap(), ["a", "b"]);
    assert_eq!(ds.split("val").unwrap(), ["c", "b"]);
    invalid_argument(&ds.split("test").unwrap_err(), "splits: train, val");
    assert!(ds.has_features("a") && !ds.has_features("c"));
    assert_eq!(ds.load_scene("a").unwrap(), scene("a", Some(4)));
    assert_eq!(ds.load_scene("c").unwrap(), scene("c", None));
    invalid_argument(&ds.load_scene("zzz").unwrap_err(), "no scene \"zzz\"");
    assert_eq!(ds.scene_path("a"), root.join("scenes/a.safetensors"));

    assert_eq!(ds.gt_path("a"), None);
    std::fs::create_dir_all(root.join("gt")).unwrap();
    std::fs::write(root.join("gt/a.txt"), "0\n1001\n1001\n").unwrap();
    assert_eq!(ds.gt_path("a"), Some(root.join("gt/a.txt")));

    // A second create over it is refused.
    invalid_argument(
        &Dataset::create(&root, manifest(4)).unwrap_err(),
        "already exists",
    );
}

#[test]
fn feature_dimension_is_enforced() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let ds = build(&root);
    let e = ds.write_scene(&scene("a", Some(5))).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidArray { array, .. } if array == "sp_feature")
            && e.to_string()
                .contains("feature dimension 5, dataset.toml says feature_dim = 4"),
        "{e}"
    );
    let e = ds.write_scene(&scene("c", Some(4))).unwrap_err();
    assert!(
        e.to_string()
            .contains("lists the scene in without_features"),
        "{e}"
    );
    invalid_argument(
        &ds.write_scene(&scene("a/evil", Some(4))).unwrap_err(),
        "not allowed",
    );

    // A file with the wrong dimension put there behind the dataset's back.
    let other = Dataset::create(&dir.path().join("other"), manifest(3)).unwrap();
    other.write_scene(&scene("a", Some(3))).unwrap();
    std::fs::copy(other.scene_path("a"), ds.scene_path("a")).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let e = ds.load_scene("a").unwrap_err();
    assert!(
        matches!(&e, Error::InvalidArray { array, .. } if array == "sp_feature")
            && e.to_string().contains("a.safetensors")
            && e.to_string().contains("feature dimension 3"),
        "{e}"
    );
    // A dataset without features refuses scenes with features.
    let none = Dataset::create(&dir.path().join("none"), manifest(0)).unwrap();
    let e = none.write_scene(&scene("a", Some(3))).unwrap_err();
    assert!(e.to_string().contains("feature_dim = 0"), "{e}");
    none.write_scene(&scene("a", None)).unwrap();
}

#[test]
fn broken_folders_give_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    build(&root);
    let toml_path = root.join("dataset.toml");
    let good = std::fs::read_to_string(&toml_path).unwrap();

    // Not TOML at all.
    std::fs::write(&toml_path, "name = \"x\nfeature_dim = 4\n").unwrap();
    let e = Dataset::open(&root).unwrap_err();
    assert!(
        matches!(e, Error::Format { .. }) && e.to_string().contains("dataset.toml"),
        "{e}"
    );

    // A field of the wrong type.
    std::fs::write(
        &toml_path,
        good.replace("feature_dim = 4", "feature_dim = \"four\""),
    )
    .unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("dataset.toml") && e.contains("feature_dim"),
        "{e}"
    );

    // A missing field.
    std::fs::write(&toml_path, good.replace("feature_dim = 4\n", "")).unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("dataset.toml") && e.contains("feature_dim"),
        "{e}"
    );

    // An unknown (misspelt) field.
    std::fs::write(&toml_path, format!("without_feature = []\n{good}")).unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("dataset.toml") && e.contains("without_feature"),
        "{e}"
    );

    // A bad scene name in a split.
    std::fs::write(&toml_path, good.replace("\"a\"", "\"a/b\"")).unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("dataset.toml") && e.contains("splits.train"),
        "{e}"
    );

    // A listed scene whose file is missing.
    std::fs::write(&toml_path, &good).unwrap();
    Dataset::open(&root).unwrap();
    std::fs::remove_file(root.join("scenes/b.safetensors")).unwrap();
    let e = Dataset::open(&root).unwrap_err().to_string();
    assert!(
        e.contains("dataset.toml") && e.contains("\"b\"") && e.contains("does not exist"),
        "{e}"
    );

    // No dataset at all.
    let e = Dataset::open(&dir.path().join("nothing")).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("dataset.toml"),
        "{e}"
    );
}
