//! Scene files: write → read round trips and malformed files.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use foundobj_core::scene_file::{read_scene, write_scene};
use foundobj_core::{Csr, Error, Features, Scene};
use safetensors::{Dtype, SafeTensors, View};

/// A small scene: 7 points, 3 superpoints, an empty adjacency row, optional features and faces.
fn scene(features: bool, faces: bool) -> Scene {
    let xyz = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.5, 0.25, -0.125],
        [1e-7, -3.5, 2.0],
        [9.0, 9.0, 9.0],
        [-1.0, 2.0, 3.0],
    ];
    Scene {
        name: "scene0001_00".into(),
        rgb: (0..7)
            .map(|i| [i as u8, 2 * i as u8, 255 - i as u8])
            .collect(),
        normal: (0..7).map(|i| [0.0, i as f32 / 7.0, 1.0]).collect(),
        superpoint: vec![0, 0, 1, 2, 1, 2, 0],
        sp_feature: features
            .then(|| Features::new(3, 4, (0..12).map(|v| v as f32 * 0.5 - 1.0).collect()).unwrap()),
        neighbours: Csr::from_rows(&[vec![1, 2], vec![0], vec![0]]),
        adjacency: Csr::from_rows(&[vec![1], vec![0], vec![]]),
        faces: faces.then(|| vec![[0, 1, 2], [3, 4, 5], [6, 0, 3]]),
        xyz,
    }
}

#[test]
fn round_trip_with_and_without_features_and_faces() {
    let dir = tempfile::tempdir().unwrap();
    for (features, faces) in [(true, true), (true, false), (false, true), (false, false)] {
        let s = scene(features, faces);
        let path = dir.path().join(format!("s_{features}_{faces}.safetensors"));
        write_scene(&path, &s).unwrap();
        assert_eq!(
            read_scene(&path).unwrap(),
            s,
            "features {features} faces {faces}"
        );
    }
}

#[test]
fn zero_length_csr_and_name_fallback() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = scene(false, false);
    s.neighbours = Csr::from_rows(&[Vec::<u32>::new(), vec![], vec![]]);
    s.adjacency = s.neighbours.clone();
    s.faces = Some(vec![]);
    s.sp_feature = Some(Features::new(3, 0, vec![]).unwrap());
    let path = dir.path().join("empty.safetensors");
    write_scene(&path, &s).unwrap();
    assert_eq!(read_scene(&path).unwrap(), s);

    // No name in the metadata: the file stem.
    s.name = String::new();
    let path = dir.path().join("scene0042_01.safetensors");
    write_scene(&path, &s).unwrap();
    assert_eq!(read_scene(&path).unwrap().name, "scene0042_01");
}

#[test]
fn write_validates_first() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = scene(true, true);
    s.xyz[3][1] = f32::NAN;
    let path = dir.path().join("bad.safetensors");
    let e = write_scene(&path, &s).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidArray { array, .. } if array == "xyz"),
        "{e}"
    );
    assert!(!path.exists());
}

// ---- malformed files, built by editing the arrays of a valid file ----

type Arrays = BTreeMap<String, (Dtype, Vec<usize>, Vec<u8>)>;

struct Raw<'a>(&'a (Dtype, Vec<usize>, Vec<u8>));

impl View for Raw<'_> {
    fn dtype(&self) -> Dtype {
        self.0.0
    }
    fn shape(&self) -> &[usize] {
        &self.0.1
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.0.2)
    }
    fn data_len(&self) -> usize {
        self.0.2.len()
    }
}

fn valid_arrays(dir: &Path) -> Arrays {
    let path = dir.join("valid.safetensors");
    write_scene(&path, &scene(true, true)).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    st.tensors()
        .into_iter()
        .map(|(k, t)| (k, (t.dtype(), t.shape().to_vec(), t.data().to_vec())))
        .collect()
}

fn scene_metadata() -> HashMap<String, String> {
    HashMap::from([
        ("format".into(), "foundobj-scene".into()),
        ("version".into(), "1".into()),
        ("name".into(), "x".into()),
    ])
}

fn write_raw(path: &Path, arrays: &Arrays, meta: Option<HashMap<String, String>>) {
    let bytes = safetensors::serialize(arrays.iter().map(|(k, v)| (k, Raw(v))), meta).unwrap();
    std::fs::write(path, bytes).unwrap();
}

/// Writes `arrays` edited by `edit` and returns the error of reading it.
fn error_after(edit: impl FnOnce(&mut Arrays)) -> Error {
    let dir = tempfile::tempdir().unwrap();
    let mut arrays = valid_arrays(dir.path());
    edit(&mut arrays);
    let path = dir.path().join("bad.safetensors");
    write_raw(&path, &arrays, Some(scene_metadata()));
    match read_scene(&path) {
        Ok(_) => panic!("a malformed scene was accepted"),
        Err(e) => e,
    }
}

fn assert_array(e: &Error, name: &str, needle: &str) {
    let msg = e.to_string();
    assert!(
        matches!(e, Error::InvalidArray { array, .. } if array == name) && msg.contains(needle),
        "expected array {name} / {needle:?}, got: {msg}"
    );
}

fn set_u32(a: &mut Arrays, name: &str, i: usize, v: u32) {
    a.get_mut(name).unwrap().2[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn missing_array() {
    let e = error_after(|a| {
        a.remove("normal");
    });
    assert_array(&e, "normal", "missing");
}

#[test]
fn wrong_dtype() {
    let e = error_after(|a| {
        let (_, shape, data) = a["xyz"].clone();
        let wide = data
            .chunks_exact(4)
            .flat_map(|c| (f32::from_le_bytes(c.try_into().unwrap()) as f64).to_le_bytes())
            .collect();
        a.insert("xyz".into(), (Dtype::F64, shape, wide));
    });
    assert_array(&e, "xyz", "dtype F64, expected F32");
}

#[test]
fn wrong_shape_and_mismatched_n() {
    let e = error_after(|a| {
        let v = a.get_mut("normal").unwrap();
        v.1 = vec![3, 7];
    });
    assert_array(
        &e,
        "normal",
        "shape [3, 7], expected [N, 3] (N = 7 from xyz)",
    );
    let e = error_after(|a| {
        let v = a.get_mut("rgb").unwrap();
        v.1 = vec![6, 3];
        v.2.truncate(18);
    });
    assert_array(&e, "rgb", "shape [6, 3], expected [N, 3] (N = 7");
    let e = error_after(|a| {
        let v = a.get_mut("xyz").unwrap();
        v.1 = vec![21];
    });
    assert_array(&e, "xyz", "shape [21], expected [N, 3]");
}

#[test]
fn nan_in_xyz() {
    let e = error_after(|a| {
        a.get_mut("xyz").unwrap().2[16..20].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    assert_array(&e, "xyz", "point 1 has a non-finite coordinate");
}

#[test]
fn superpoint_id_out_of_range() {
    let e = error_after(|a| set_u32(a, "superpoint", 4, 3));
    assert_array(
        &e,
        "superpoint",
        "point 4 has superpoint id 3, out of range 0..3",
    );
}

#[test]
fn csr_last_offset_not_len() {
    let e = error_after(|a| set_u32(a, "nbr_offset", 3, 3));
    assert_array(&e, "nbr_offset/nbr_id", "last offset 3 != 4 ids");
    let e = error_after(|a| set_u32(a, "adj_id", 0, 5));
    assert_array(&e, "adj_offset/adj_id", "out of range 0..3");
}

#[test]
fn sp_feature_rows_not_k() {
    let e = error_after(|a| {
        let v = a.get_mut("sp_feature").unwrap();
        v.1 = vec![2, 4];
        v.2.truncate(32);
    });
    assert_array(&e, "sp_feature", "shape [2, 4], expected [K, C] (K = 3");
}

#[test]
fn bad_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let arrays = valid_arrays(dir.path());
    let path = dir.path().join("bad.safetensors");
    write_raw(&path, &arrays, None);
    assert_array(&read_scene(&path).unwrap_err(), "__metadata__", "missing");
    let mut meta = scene_metadata();
    meta.insert("format".into(), "something-else".into());
    write_raw(&path, &arrays, Some(meta));
    assert_array(
        &read_scene(&path).unwrap_err(),
        "__metadata__",
        "\"something-else\"",
    );
    let mut meta = scene_metadata();
    meta.insert("version".into(), "2".into());
    write_raw(&path, &arrays, Some(meta));
    assert_array(
        &read_scene(&path).unwrap_err(),
        "__metadata__",
        "version \"2\"",
    );
}

#[test]
fn truncated_file_names_the_array() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.safetensors");
    write_scene(&path, &scene(true, true)).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // The last array in the file (F32 arrays come first, sorted by name; then U32 by name;
    // then U8): rgb. Cut 5 bytes of it.
    std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
    assert_array(&read_scene(&path).unwrap_err(), "rgb", "truncated");
    // Cut into the header: a format error naming the file.
    std::fs::write(&path, &bytes[..30]).unwrap();
    let e = read_scene(&path).unwrap_err();
    assert!(
        matches!(e, Error::Format { .. }) && e.to_string().contains("t.safetensors"),
        "{e}"
    );
    assert!(e.to_string().contains("truncated"), "{e}");
    std::fs::write(&path, &bytes[..3]).unwrap();
    let e = read_scene(&path).unwrap_err();
    assert!(matches!(e, Error::Format { .. }), "{e}");
    // Trailing bytes.
    let mut long = bytes.clone();
    long.extend([0u8; 4]);
    std::fs::write(&path, &long).unwrap();
    let e = read_scene(&path).unwrap_err();
    assert!(
        e.to_string().contains("4 bytes after the last array"),
        "{e}"
    );
}
