//! PLY reader and writer: reference meshes, round trips, malformed inputs.

mod common;

use std::io::Cursor;
use std::path::Path;

use foundobj_core::Mesh;
use foundobj_core::ply::{PlyEncoding, read_ply, read_ply_from, write_ply, write_ply_to};
use proptest::prelude::*;

fn mesh_path(name: &str) -> std::path::PathBuf {
    common::fixtures().join("meshes").join(name)
}

fn from_bytes(bytes: &[u8]) -> foundobj_core::Result<Mesh> {
    read_ply_from(Cursor::new(bytes), Path::new("test.ply"))
}

fn error_of(bytes: &[u8]) -> String {
    match from_bytes(bytes) {
        Ok(m) => panic!("expected an error, got a mesh of {} vertices", m.len()),
        Err(e) => e.to_string(),
    }
}

fn to_bytes(mesh: &Mesh, enc: PlyEncoding) -> Vec<u8> {
    let mut out = Vec::new();
    write_ply_to(&mut out, mesh, enc).unwrap();
    out
}

#[test]
fn bunny_ascii_loads() {
    let m = read_ply(&mesh_path("bunny.ply")).unwrap();
    assert_eq!(m.vertices.len(), 8171);
    assert_eq!(m.faces.len(), 16301);
    assert!(m.colors.is_none() && m.alpha.is_none() && m.normals.is_none());
    // First vertex line: -0.036872 0.127727 0.00440925 0.850855 0.5
    assert_eq!(m.vertices[0], [-0.036872, 0.127727, 0.00440925]);
    assert!(m.faces.iter().flatten().all(|&v| (v as usize) < 8171));
}

#[test]
fn chair_binary_le_loads_with_colours() {
    let m = read_ply(&mesh_path("chair24765.ply")).unwrap();
    assert_eq!(m.vertices.len(), 1509);
    assert_eq!(m.faces.len(), 3006);
    assert_eq!(m.colors.as_ref().map(Vec::len), Some(1509));
    assert_eq!(m.alpha.as_ref().map(Vec::len), Some(1509));
    assert!(m.normals.is_none());
    assert!(m.vertices.iter().flatten().all(|c| c.is_finite()));
    assert!(m.faces.iter().flatten().all(|&v| (v as usize) < 1509));
}

#[test]
fn chair_survives_every_encoding() {
    let m = read_ply(&mesh_path("chair24765.ply")).unwrap();
    for enc in [
        PlyEncoding::Ascii,
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        assert_eq!(from_bytes(&to_bytes(&m, enc)).unwrap(), m, "{enc:?}");
    }
}

#[test]
fn bunny_resaved_big_endian_equals_ascii_load() {
    let ascii = read_ply(&mesh_path("bunny.ply")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bunny_be.ply");
    write_ply(&path, &ascii, PlyEncoding::BinaryBigEndian).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(String::from_utf8_lossy(&bytes[..40]).contains("binary_big_endian"));
    assert_eq!(read_ply(&path).unwrap(), ascii);
    // Only the renamed file is left, no temporary.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

const TRI_HEADER: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n\
property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";

#[test]
fn ascii_header_count_larger_than_body() {
    let text = format!("{TRI_HEADER}0 0 0\n1 0 0\n");
    let e = error_of(text.as_bytes());
    assert!(
        e.contains("declares 3 vertex rows") && e.contains("ends after 2"),
        "{e}"
    );
}

#[test]
fn nan_coordinate_names_the_vertex() {
    let text = format!("{TRI_HEADER}0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
    let e = error_of(text.as_bytes());
    assert!(e.contains("vertex 1") && e.contains("non-finite"), "{e}");
}

#[test]
fn face_index_out_of_range_names_the_face() {
    let text = format!("{TRI_HEADER}0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
    let e = error_of(text.as_bytes());
    assert!(e.contains("face 0") && e.contains("out of range"), "{e}");
}

#[test]
fn truncated_binary_names_the_row() {
    let m = read_ply(&mesh_path("chair24765.ply")).unwrap();
    let bytes = to_bytes(&m, PlyEncoding::BinaryLittleEndian);
    let header_len = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    // Cut inside vertex 812 (16 bytes per vertex: 3 floats + 4 uchar).
    let cut = header_len + 812 * 16 + 5;
    let e = error_of(&bytes[..cut]);
    assert!(e.contains("truncated: vertex 812 of 1509"), "{e}");
    // Cut inside the faces (13 bytes each).
    let cut = header_len + 1509 * 16 + 100 * 13 + 7;
    let e = error_of(&bytes[..cut]);
    assert!(e.contains("truncated: face 100 of 3006"), "{e}");
}

#[test]
fn unknown_property_type() {
    let e =
        error_of(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n1\n");
    assert!(
        e.contains("unknown property type") && e.contains("float128"),
        "{e}"
    );
}

#[test]
fn missing_vertex_element_or_x() {
    let e = error_of(b"ply\nformat ascii 1.0\nelement point 1\nproperty float x\nend_header\n1\n");
    assert!(e.contains("no vertex element"), "{e}");
    let e = error_of(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float z\nend_header\n1 2\n",
    );
    assert!(e.contains("no property x"), "{e}");
}
