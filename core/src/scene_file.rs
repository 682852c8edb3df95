//! Scene files: one [`Scene`] as a safetensors file (`scenes/<scene>.safetensors`, DESIGN §4).
//!
//! Arrays (all little-endian, row-major):
//!
//! | array        | dtype | shape     | content                                    |
//! |--------------|-------|-----------|--------------------------------------------|
//! | `xyz`        | F32   | `[N, 3]`  | point positions                            |
//! | `rgb`        | U8    | `[N, 3]`  | point colours                              |
//! | `normal`     | F32   | `[N, 3]`  | point normals                              |
//! | `superpoint` | U32   | `[N]`     | superpoint id of every point, `0..K`       |
//! | `sp_feature` | F32   | `[K, C]`  | semantic features (omitted when none)      |
//! | `nbr_offset` | U32   | `[K + 1]` | contact neighbours, CSR offsets            |
//! | `nbr_id`     | U32   | `[E]`     | contact neighbours, CSR ids                |
//! | `adj_offset` | U32   | `[K + 1]` | distance adjacency, CSR offsets            |
//! | `adj_id`     | U32   | `[E2]`    | distance adjacency, CSR ids                |
//! | `faces`      | U32   | `[F, 3]`  | mesh triangles (omitted when none)         |
//!
//! The safetensors metadata is `{"format": "foundobj-scene", "version": "1", "name": <name>}`.
//! Arrays the format does not know are ignored, so later versions can add some.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensorError, SafeTensors, View};

use crate::atomic::write_atomic;
use crate::csr::Csr;
use crate::scene::{Features, Scene};
use crate::{Error, Result};

/// The `format` metadata value of a scene file.
pub const SCENE_FORMAT: &str = "foundobj-scene";
/// The `version` metadata value written by [`write_scene`] (the only one [`read_scene`] reads).
pub const SCENE_VERSION: &str = "1";

/// The key under which safetensors keeps the metadata, used as the array name in its errors.
const METADATA: &str = "__metadata__";

/// Writes `scene` to `path` atomically (temporary file in the same folder, fsync, rename), after
/// checking it with [`Scene::validate`].
pub fn write_scene(path: &Path, scene: &Scene) -> Result<()> {
    scene.validate(path)?;
    let n = scene.xyz.len();
    let k = scene.num_superpoints();
    let mut arrays: Vec<(&str, Owned)> = vec![
        ("xyz", Owned::f32(vec![n, 3], scene.xyz.iter().flatten())),
        (
            "rgb",
            Owned {
                dtype: Dtype::U8,
                shape: vec![n, 3],
                data: scene.rgb.iter().flatten().copied().collect(),
            },
        ),
        (
            "normal",
            Owned::f32(vec![n, 3], scene.normal.iter().flatten()),
        ),
        ("superpoint", Owned::u32(vec![n], &scene.superpoint)),
        (
            "nbr_offset",
            Owned::u32(vec![k + 1], &scene.neighbours.offset),
        ),
        (
            "nbr_id",
            Owned::u32(vec![scene.neighbours.id.len()], &scene.neighbours.id),
        ),
        (
            "adj_offset",
            Owned::u32(vec![k + 1], &scene.adjacency.offset),
        ),
        (
            "adj_id",
            Owned::u32(vec![scene.adjacency.id.len()], &scene.adjacency.id),
        ),
    ];
    if let Some(f) = &scene.sp_feature {
        arrays.push(("sp_feature", Owned::f32(vec![f.rows, f.dim], &f.data)));
    }
    if let Some(faces) = &scene.faces {
        arrays.push((
            "faces",
            Owned::u32(vec![faces.len(), 3], faces.iter().flatten()),
        ));
    }
    let metadata = HashMap::from([
        ("format".to_string(), SCENE_FORMAT.to_string()),
        ("version".to_string(), SCENE_VERSION.to_string()),
        ("name".to_string(), scene.name.clone()),
    ]);
    let bytes = safetensors::serialize(arrays, Some(metadata))
        .map_err(|e| Error::format(path, format!("cannot encode the scene: {e}")))?;
    let bytes = sorted_header(bytes).map_err(|e| Error::format(path, e))?;
    write_atomic(path, |w| w.write_all(&bytes))
}

/// safetensors encodes its metadata from a `HashMap`, so key order (and the file's bytes)
/// would change from run to run. Re-encodes the JSON header with sorted keys, same length
/// (padding restored), so that the same scene always gives the same file.
fn sorted_header(mut bytes: Vec<u8>) -> std::result::Result<Vec<u8>, String> {
    let n = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize)
        .filter(|&n| 8 + n <= bytes.len())
        .ok_or("encoded scene has no header")?;
    let header: serde_json::Value =
        serde_json::from_slice(&bytes[8..8 + n]).map_err(|e| format!("encoded header: {e}"))?;
    let mut text = serde_json::to_vec(&header).map_err(|e| format!("encoded header: {e}"))?;
    if text.len() > n {
        return Err("re-encoded header is longer than the original".into());
    }
    text.resize(n, b' ');
    bytes[8..8 + n].copy_from_slice(&text);
    Ok(bytes)
}

/// Reads a scene file written by [`write_scene`] (memory-mapped), checks every array's dtype and
/// shape, then the whole scene with [`Scene::validate`]. The scene's name is the metadata `name`,
/// or the file stem when the metadata has none.
pub fn read_scene(path: &Path) -> Result<Scene> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    if len < 8 {
        return Err(Error::format(
            path,
            format!("not a safetensors file: {len} bytes, shorter than its 8-byte header length"),
        ));
    }
    // SAFETY: the map is only read while `file` is open, and read-only. As with every memory
    // map, another process truncating the file meanwhile would fault; scene files are written
    // by rename (never in place), so a reader keeps the old file's pages.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
    read_scene_bytes(&map, path)
}

/// Decodes a scene from the bytes of a scene file; `origin` names it in errors.
pub fn read_scene_bytes(bytes: &[u8], origin: &Path) -> Result<Scene> {
    let tensors = SafeTensors::deserialize(bytes).map_err(|e| container_error(bytes, origin, e))?;
    let (_, meta) =
        SafeTensors::read_metadata(bytes).map_err(|e| container_error(bytes, origin, e))?;
    let bad = |array: &str, problem: String| Error::array(origin, array, problem);

    let name = scene_name(&meta, origin)?;

    let req = |array: &str| {
        tensors
            .tensor(array)
            .map_err(|_| bad(array, "missing".into()))
    };
    let opt = |array: &str| tensors.tensor(array).ok();
    let check = |array: &str,
                 t: &safetensors::tensor::TensorView,
                 dtype: Dtype,
                 expected: &[Option<usize>],
                 names: &str| check_array(origin, array, t, dtype, expected, names);

    let xyz = req("xyz")?;
    check("xyz", &xyz, Dtype::F32, &[None, Some(3)], "[N, 3]")?;
    let n = xyz.shape()[0];
    let with_n = |s: &str| format!("{s} (N = {n} from xyz)");

    let rgb = req("rgb")?;
    check(
        "rgb",
        &rgb,
        Dtype::U8,
        &[Some(n), Some(3)],
        &with_n("[N, 3]"),
    )?;
    let normal = req("normal")?;
    check(
        "normal",
        &normal,
        Dtype::F32,
        &[Some(n), Some(3)],
        &with_n("[N, 3]"),
    )?;
    let superpoint = req("superpoint")?;
    check(
        "superpoint",
        &superpoint,
        Dtype::U32,
        &[Some(n)],
        &with_n("[N]"),
    )?;

    let nbr_offset = req("nbr_offset")?;
    check("nbr_offset", &nbr_offset, Dtype::U32, &[None], "[K + 1]")?;
    let k1 = nbr_offset.shape()[0];
    let with_k = |s: &str| format!("{s} (K + 1 = {k1} from nbr_offset)");
    let nbr_id = req("nbr_id")?;
    check("nbr_id", &nbr_id, Dtype::U32, &[None], "[E]")?;
    let adj_offset = req("adj_offset")?;
    check(
        "adj_offset",
        &adj_offset,
        Dtype::U32,
        &[Some(k1)],
        &with_k("[K + 1]"),
    )?;
    let adj_id = req("adj_id")?;
    check("adj_id", &adj_id, Dtype::U32, &[None], "[E2]")?;

    let sp_feature = match opt("sp_feature") {
        Some(t) => {
            let k = k1.saturating_sub(1);
            check(
                "sp_feature",
                &t,
                Dtype::F32,
                &[Some(k), None],
                &format!("[K, C] (K = {k} from nbr_offset)"),
            )?;
            let (rows, dim) = (t.shape()[0], t.shape()[1]);
            Some(Features {
                rows,
                dim,
                data: f32s(t.data()),
            })
        }
        None => None,
    };
    let faces = match opt("faces") {
        Some(t) => {
            check("faces", &t, Dtype::U32, &[None, Some(3)], "[F, 3]")?;
            Some(triples(&u32s(t.data())))
        }
        None => None,
    };

    let scene = Scene {
        name,
        xyz: triples(&f32s(xyz.data())),
        rgb: rgb
            .data()
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
        normal: triples(&f32s(normal.data())),
        superpoint: u32s(superpoint.data()),
        sp_feature,
        neighbours: Csr {
            offset: u32s(nbr_offset.data()),
            id: u32s(nbr_id.data()),
        },
        adjacency: Csr {
            offset: u32s(adj_offset.data()),
            id: u32s(adj_id.data()),
        },
        faces,
    };
    scene.validate(origin)?;
    Ok(scene)
}

/// The scene's name from the file's metadata (format and version checked), or the file stem
/// when the metadata names none.
fn scene_name(meta: &safetensors::tensor::Metadata, origin: &Path) -> Result<String> {
    let bad = |array: &str, problem: String| Error::array(origin, array, problem);
    let Some(meta) = meta.metadata() else {
        return Err(bad(
            METADATA,
            format!("missing (expected format \"{SCENE_FORMAT}\")"),
        ));
    };
    match meta.get("format").map(String::as_str) {
        Some(SCENE_FORMAT) => {}
        Some(other) => {
            return Err(bad(
                METADATA,
                format!("format {other:?}, expected \"{SCENE_FORMAT}\""),
            ));
        }
        None => {
            return Err(bad(
                METADATA,
                format!("no format entry (expected \"{SCENE_FORMAT}\")"),
            ));
        }
    }
    match meta.get("version").map(String::as_str) {
        Some(SCENE_VERSION) => {}
        Some(other) => {
            return Err(bad(
                METADATA,
                format!("version {other:?}, this reader reads version \"{SCENE_VERSION}\""),
            ));
        }
        None => return Err(bad(METADATA, "no version entry".into())),
    }
    Ok(match meta.get("name") {
        Some(n) if !n.is_empty() => n.clone(),
        _ => origin
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
    })
}

/// Checks an array's dtype and shape; `None` in `expected` is a free dimension, `names`
/// spells the expected shape in the error.
fn check_array(
    origin: &Path,
    array: &str,
    t: &safetensors::tensor::TensorView,
    dtype: Dtype,
    expected: &[Option<usize>],
    names: &str,
) -> Result<()> {
    let bad = |problem: String| Error::array(origin, array, problem);
    if t.dtype() != dtype {
        return Err(bad(format!("dtype {:?}, expected {dtype:?}", t.dtype())));
    }
    let shape = t.shape();
    let fits = shape.len() == expected.len()
        && shape
            .iter()
            .zip(expected)
            .all(|(&s, e)| e.is_none_or(|e| e == s));
    if !fits {
        return Err(bad(format!("shape {shape:?}, expected {names}")));
    }
    Ok(())
}

/// An owned little-endian array for the safetensors writer.
struct Owned {
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

impl Owned {
    fn f32<'a>(shape: Vec<usize>, values: impl IntoIterator<Item = &'a f32>) -> Owned {
        Owned {
            dtype: Dtype::F32,
            shape,
            data: values.into_iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    fn u32<'a>(shape: Vec<usize>, values: impl IntoIterator<Item = &'a u32>) -> Owned {
        Owned {
            dtype: Dtype::U32,
            shape,
            data: values.into_iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
}

impl View for Owned {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.data)
    }
    fn data_len(&self) -> usize {
        self.data.len()
    }
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn u32s(bytes: &[u8]) -> Vec<u32> {
    bytes
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn triples<T: Copy>(v: &[T]) -> Vec<[T; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// Explains why the safetensors container could not be read. A file cut short names the first
/// array whose data is missing.
fn container_error(bytes: &[u8], origin: &Path, e: SafeTensorError) -> Error {
    match e {
        SafeTensorError::MetadataIncompleteBuffer | SafeTensorError::InvalidHeaderLength => {
            if let Some(err) = diagnose_length(bytes, origin) {
                return err;
            }
        }
        SafeTensorError::InvalidOffset(name) => {
            return Error::array(
                origin,
                &name,
                "data offsets do not follow the previous array's",
            );
        }
        _ => {}
    }
    Error::format(origin, format!("not a readable safetensors file: {e}"))
}

/// For a file whose length does not match its header: which array is cut short (or how many
/// bytes trail the last one).
fn diagnose_length(bytes: &[u8], origin: &Path) -> Option<Error> {
    let n = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?) as usize;
    let Some(header) = bytes.get(8..8usize.checked_add(n)?) else {
        return Some(Error::format(
            origin,
            format!(
                "truncated: the header declares {n} bytes of JSON but the file has {} bytes",
                bytes.len()
            ),
        ));
    };
    let json: serde_json::Map<String, serde_json::Value> = serde_json::from_slice(header).ok()?;
    let mut arrays: Vec<(String, usize, usize)> = json
        .iter()
        .filter(|(k, _)| k.as_str() != METADATA)
        .filter_map(|(k, v)| {
            let off = v.get("data_offsets")?.as_array()?;
            let a = off.first()?.as_u64()? as usize;
            let b = off.get(1)?.as_u64()? as usize;
            Some((k.clone(), a, b))
        })
        .collect();
    arrays.sort_by_key(|&(_, a, b)| (a, b));
    let available = bytes.len() - 8 - n;
    let expected = arrays.iter().map(|a| a.2).max().unwrap_or(0);
    if let Some((name, a, b)) = arrays.iter().find(|a| a.2 > available) {
        return Some(Error::array(
            origin,
            name,
            format!(
                "truncated: its data is bytes {a}..{b} of the data section, which ends at \
                 {available} (file is {} bytes, expected {})",
                bytes.len(),
                8 + n + expected
            ),
        ));
    }
    (available > expected).then(|| {
        Error::format(
            origin,
            format!(
                "{} bytes after the last array (file is {} bytes, expected {})",
                available - expected,
                bytes.len(),
                8 + n + expected
            ),
        )
    })
}
