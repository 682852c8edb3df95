//! The PLY reader on arbitrary bytes: never panics; a mesh it accepts survives a binary
//! write and read unchanged (bit for bit).
#![no_main]

use std::path::Path;

use foundobj_core::Mesh;
use foundobj_core::ply::{PlyEncoding, read_ply_from, write_ply_to};
use libfuzzer_sys::fuzz_target;

fn bits(v: &[[f32; 3]]) -> Vec<[u32; 3]> {
    v.iter().map(|p| p.map(f32::to_bits)).collect()
}

fn same(a: &Mesh, b: &Mesh) -> bool {
    bits(&a.vertices) == bits(&b.vertices)
        && a.colors == b.colors
        && a.alpha == b.alpha
        && a.normals.as_deref().map(bits) == b.normals.as_deref().map(bits)
        && a.faces == b.faces
}

fuzz_target!(|data: &[u8]| {
    let origin = Path::new("fuzz.ply");
    let Ok(mesh) = read_ply_from(data, origin) else {
        return;
    };
    let mut out = Vec::new();
    write_ply_to(&mut out, &mesh, PlyEncoding::BinaryLittleEndian)
        .expect("an accepted mesh can be written");
    let back = read_ply_from(out.as_slice(), origin).expect("a written mesh reads back");
    assert!(same(&mesh, &back), "binary round trip changed the mesh");
});
