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

#[test]
fn ascii_row_token_counts_and_bad_numbers() {
    let e = error_of(format!("{TRI_HEADER}0 0 0\n1 0\n0 1 0\n3 0 1 2\n").as_bytes());
    assert!(
        e.contains("vertex 1 (line 11)") && e.contains("too few values"),
        "{e}"
    );
    let e = error_of(format!("{TRI_HEADER}0 0 0\n1 0 0 7\n0 1 0\n3 0 1 2\n").as_bytes());
    assert!(
        e.contains("vertex 1 (line 11)") && e.contains("too many values"),
        "{e}"
    );
    let e = error_of(format!("{TRI_HEADER}0 0 0\n1 0 0\n0 1x 0\n3 0 1 2\n").as_bytes());
    assert!(
        e.contains("vertex 2") && e.contains("\"1x\" is not a valid float"),
        "{e}"
    );
    let e = error_of(format!("{TRI_HEADER}0 0 0\n1 0 0\n0 1 0\n3 0 1 2 0\n").as_bytes());
    assert!(e.contains("face 0") && e.contains("too many values"), "{e}");
    let e = error_of(format!("{TRI_HEADER}0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n0 0 0\n").as_bytes());
    assert!(
        e.contains("line 14") && e.contains("more rows than the header"),
        "{e}"
    );
    // uchar out of its range
    let e = error_of(format!("{TRI_HEADER}0 0 0\n1 0 0\n0 1 0\n300 0 1 2\n").as_bytes());
    assert!(e.contains("\"300\" is not a valid uchar"), "{e}");
}

#[test]
fn header_errors() {
    let e = error_of(b"plx\nformat ascii 1.0\nend_header\n");
    assert!(e.contains("not a PLY file"), "{e}");
    let e = error_of(b"");
    assert!(e.contains("not a PLY file"), "{e}");
    let e = error_of(b"ply\nformat binary_middle_endian 1.0\nend_header\n");
    assert!(
        e.contains("line 2") && e.contains("unknown PLY format"),
        "{e}"
    );
    let e = error_of(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n");
    assert!(e.contains("no end_header"), "{e}");
    let e = error_of(b"ply\nelement vertex 0\nproperty float x\nend_header\n");
    assert!(e.contains("no format line"), "{e}");
    let e = error_of(b"ply\nformat ascii 1.0\nelement vertex many\nend_header\n");
    assert!(e.contains("line 3") && e.contains("\"many\""), "{e}");
    let e = error_of(b"ply\nformat ascii 1.0\nproperty float x\nend_header\n");
    assert!(e.contains("before any element"), "{e}");
}

#[test]
fn face_errors() {
    let e = error_of(format!("{TRI_HEADER}0 0 0\n1 0 0\n0 1 0\n2 0 1\n").as_bytes());
    assert!(e.contains("face 0 has 2 corners"), "{e}");
    let e = error_of(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
property float z\nelement face 1\nproperty list uchar short vertex_index\nend_header\n\
0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n",
    );
    assert!(e.contains("face 0") && e.contains("vertex index -1"), "{e}");
    let e = error_of(
        b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n\
property float z\nelement face 0\nproperty list uchar int corners\nend_header\n",
    );
    assert!(e.contains("vertex_indices"), "{e}");
}

/// Polygons, unknown elements before and after, list properties in the vertex element, sized
/// type names, float colours, `vertex_index` name and extra face properties.
#[test]
fn general_ascii_layout() {
    let text = b"ply\r\nformat ascii 1.0\r\ncomment hello\r\nobj_info made by hand\r\n\
element camera 2\r\nproperty list uint8 float32 params\r\nproperty int16 id\r\n\
element vertex 5\r\nproperty double z\r\nproperty float64 x\r\nproperty list uchar uint tags\r\n\
property int8 y\r\nproperty float red\r\nproperty float green\r\nproperty float blue\r\n\
property float nx\r\nproperty float ny\r\nproperty float nz\r\n\
element face 2\r\nproperty uchar flags\r\nproperty list uint16 uint32 vertex_index\r\n\
property list uchar float texcoord\r\n\
element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\nend_header\r\n\
3 0.5 1.5 2.5 7\r\n0 -1\r\n\
0.25 1 0 0 0.0 0.5 1.0 0 0 1\r\n\
0 0 2 5 6 3 1.2 -0.3 0 0 1 0\r\n\
\r\n\
1 3 1 1 1 1 1 1 0 1 0\r\n\
1 4 0 0 0 0 0 0 0 1\r\n\
1 5 3 9 9 9 -2 0.999 0.001 1 1 0 0\r\n\
0 5 0 1 2 3 4 0\r\n\
1 3 3 2 4 2 0.5 0.5\r\n\
0 1\r\n";
    let m = from_bytes(text).unwrap();
    assert_eq!(m.vertices.len(), 5);
    assert_eq!(m.vertices[0], [1.0, 0.0, 0.25]);
    assert_eq!(m.vertices[1], [0.0, 3.0, 0.0]);
    assert_eq!(m.vertices[4], [5.0, -2.0, 1.0]);
    let colors = m.colors.as_ref().unwrap();
    assert_eq!(colors[0], [0, 128, 255]);
    assert_eq!(colors[1], [255, 0, 0]); // 1.2 clamps, -0.3 clamps
    assert_eq!(colors[4], [255, 0, 255]);
    assert!(m.alpha.is_none());
    assert_eq!(m.normals.as_ref().unwrap()[2], [0.0, 1.0, 0.0]);
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4], [3, 2, 4]]);
}

/// The same mesh, hand-encoded big-endian with mixed types, an unknown element with lists and
/// short-named colours with alpha.
#[test]
fn general_binary_big_endian_layout() {
    let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty short x\n\
property uint y\nproperty double z\nproperty list uchar int junk\nproperty uchar r\n\
property uchar g\nproperty uchar b\nproperty uchar a\nelement material 1\nproperty list int short m\n\
element face 1\nproperty list ushort ushort vertex_indices\nproperty double weight\nend_header\n"
        .to_vec();
    for (i, (x, y, z)) in [(-1i16, 2u32, 0.5f64), (3, 4, -0.25), (5, 6, 1e3)]
        .into_iter()
        .enumerate()
    {
        b.extend(x.to_be_bytes());
        b.extend(y.to_be_bytes());
        b.extend(z.to_be_bytes());
        b.push(i as u8); // junk list of i ints
        for j in 0..i as i32 {
            b.extend(j.to_be_bytes());
        }
        b.extend([10 * i as u8, 20, 30, 40]);
    }
    b.extend(2i32.to_be_bytes());
    b.extend(7i16.to_be_bytes());
    b.extend(8i16.to_be_bytes());
    b.extend(3u16.to_be_bytes());
    for v in [2u16, 1, 0] {
        b.extend(v.to_be_bytes());
    }
    b.extend(0.5f64.to_be_bytes());
    let m = from_bytes(&b).unwrap();
    assert_eq!(
        m.vertices,
        vec![[-1.0, 2.0, 0.5], [3.0, 4.0, -0.25], [5.0, 6.0, 1000.0]]
    );
    assert_eq!(m.colors.unwrap()[2], [20, 20, 30]);
    assert_eq!(m.alpha.unwrap(), vec![40, 40, 40]);
    assert_eq!(m.faces, vec![[2, 1, 0]]);
    // Dropping the last byte truncates the face.
    let e = error_of(&b[..b.len() - 1]);
    assert!(e.contains("truncated: face 0 of 1"), "{e}");
}

#[test]
fn binary_nan_and_writer_refuses_bad_meshes() {
    let m = Mesh {
        vertices: vec![[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]],
        ..Default::default()
    };
    let mut bytes = to_bytes(&m, PlyEncoding::BinaryLittleEndian);
    let n = bytes.len();
    bytes[n - 4..].copy_from_slice(&f32::INFINITY.to_le_bytes());
    let e = error_of(&bytes);
    assert!(e.contains("vertex 1 has a non-finite coordinate"), "{e}");

    let bad = Mesh {
        faces: vec![[0, 1, 2]],
        ..m.clone()
    };
    assert!(write_ply_to(Vec::new(), &bad, PlyEncoding::Ascii).is_err());
    let bad = Mesh {
        colors: Some(vec![[1, 2, 3]]),
        ..m.clone()
    };
    assert!(write_ply_to(Vec::new(), &bad, PlyEncoding::Ascii).is_err());
    let bad = Mesh {
        vertices: vec![[f32::NAN, 0.0, 0.0]],
        ..m
    };
    assert!(write_ply_to(Vec::new(), &bad, PlyEncoding::Ascii).is_err());
}

fn arb_mesh() -> impl Strategy<Value = Mesh> {
    let coord = prop_oneof![
        any::<f32>().prop_filter("finite", |v| v.is_finite()),
        -10.0f32..10.0,
        Just(0.0f32),
        Just(-0.0f32),
        Just(f32::MIN_POSITIVE),
        Just(f32::MAX),
    ];
    (1usize..30, any::<bool>(), any::<bool>(), any::<bool>()).prop_flat_map(
        move |(n, has_colors, has_alpha, has_normals)| {
            (
                proptest::collection::vec([coord.clone(), coord.clone(), coord.clone()], n),
                proptest::collection::vec(any::<[u8; 3]>(), n),
                proptest::collection::vec(any::<u8>(), n),
                proptest::collection::vec(any::<[f32; 3]>(), n),
                proptest::collection::vec([0..n as u32, 0..n as u32, 0..n as u32], 0..40),
            )
                .prop_map(move |(vertices, colors, alpha, normals, faces)| Mesh {
                    vertices,
                    colors: has_colors.then_some(colors),
                    alpha: (has_colors && has_alpha).then_some(alpha),
                    // NaN normals would not compare equal; keep them finite.
                    normals: has_normals.then(|| {
                        normals
                            .into_iter()
                            .map(|n| n.map(|c| if c.is_finite() { c } else { 0.5 }))
                            .collect()
                    }),
                    faces,
                })
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn write_read_round_trip(mesh in arb_mesh()) {
        for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian, PlyEncoding::BinaryBigEndian] {
            let back = from_bytes(&to_bytes(&mesh, enc)).unwrap();
            // Bitwise equality (so -0.0 stays -0.0).
            prop_assert_eq!(back.vertices.len(), mesh.vertices.len());
            for (a, b) in back.vertices.iter().zip(&mesh.vertices) {
                prop_assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "{:?}", enc);
            }
            prop_assert_eq!(&back, &mesh, "{:?}", enc);
        }
    }
}

/// Binary faces with the index list as the only property (the fast path): polygons, and the
/// same errors as the general path.
#[test]
fn binary_polygons_and_face_errors() {
    let header = |faces: usize| {
        format!(
            "ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\n\
             property float y\nproperty float z\nelement face {faces}\n\
             property list uchar uint vertex_indices\nend_header\n"
        )
        .into_bytes()
    };
    let mut body = Vec::new();
    for i in 0..5 {
        for c in [i as f32, 0.0, 1.0] {
            body.extend(c.to_le_bytes());
        }
    }
    let face = |idx: &[u32]| {
        let mut f = vec![idx.len() as u8];
        for v in idx {
            f.extend(v.to_le_bytes());
        }
        f
    };
    let mut ok = header(3);
    ok.extend(&body);
    ok.extend(face(&[0, 1, 2, 3, 4]));
    ok.extend(face(&[4, 3, 2]));
    ok.extend(face(&[1, 2, 3, 4]));
    let m = from_bytes(&ok).unwrap();
    assert_eq!(
        m.faces,
        vec![
            [0, 1, 2],
            [0, 2, 3],
            [0, 3, 4],
            [4, 3, 2],
            [1, 2, 3],
            [1, 3, 4]
        ]
    );

    for (bad, needle) in [
        (face(&[0, 1]), "face 1 has 2 corners"),
        (
            face(&[0, 1, 5]),
            "face 1: vertex index 5 is out of range 0..5",
        ),
        (
            face(&[0, 1, 2, 9]),
            "face 1: vertex index 9 is out of range",
        ),
    ] {
        let mut b = header(2);
        b.extend(&body);
        b.extend(face(&[0, 1, 2]));
        b.extend(bad);
        let e = error_of(&b);
        assert!(e.contains(needle), "{needle}: {e}");
    }
    // Negative index with a signed index type, in the general path (extra face property).
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\n\
property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n\
property uchar flags\nend_header\n"
        .to_vec();
    b.extend(&body);
    b.push(3);
    for v in [0i32, -2, 1] {
        b.extend(v.to_le_bytes());
    }
    b.push(0);
    let e = error_of(&b);
    assert!(e.contains("face 0: vertex index -2 is out of range"), "{e}");
}

/// Absurd header counts give errors, not huge allocations.
#[test]
fn absurd_counts() {
    let e = error_of(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\n\
property float y\nproperty float z\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0",
    );
    assert!(e.contains("truncated: vertex 1 of 1000000000000"), "{e}");
    let e = error_of(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
property float z\nelement face 1000000000000\nproperty list uchar int vertex_indices\n\
end_header\n0 0 0\n3 0 0 0\n",
    );
    assert!(
        e.contains("declares 1000000000000 face rows but the file ends after 1"),
        "{e}"
    );
}

/// Elements without properties take no room in the body, whatever their count.
#[test]
fn elements_without_properties() {
    let m = Mesh {
        vertices: vec![[1.0, 2.0, 3.0]],
        ..Default::default()
    };
    for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryBigEndian] {
        let bytes = to_bytes(&m, enc);
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let at = text.find("element vertex").unwrap();
        let mut edited = bytes[..at].to_vec();
        edited.extend(b"element marker 1000000000000\n");
        edited.extend(&bytes[at..]);
        assert_eq!(from_bytes(&edited).unwrap(), m, "{enc:?}");
    }
}
