//! Writing: the mesh check, then the header and body of each encoding.

use super::*;

pub(super) fn check_mesh(mesh: &Mesh, origin: &Path) -> Result<()> {
    let n = mesh.vertices.len();
    let bad = |m: String| Err(Error::invalid(format!("{}: {m}", origin.display())));
    if let Some(c) = &mesh.colors
        && c.len() != n
    {
        return bad(format!("mesh has {} colours for {n} vertices", c.len()));
    }
    if let Some(a) = &mesh.alpha {
        if mesh.colors.is_none() {
            return bad("mesh has alpha without colours".into());
        }
        if a.len() != n {
            return bad(format!(
                "mesh has {} alpha values for {n} vertices",
                a.len()
            ));
        }
    }
    if let Some(nr) = &mesh.normals
        && nr.len() != n
    {
        return bad(format!("mesh has {} normals for {n} vertices", nr.len()));
    }
    if let Some(i) = mesh
        .vertices
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return bad(format!(
            "vertex {i} has a non-finite coordinate {:?}",
            mesh.vertices[i]
        ));
    }
    let limit = n.min(i32::MAX as usize + 1);
    if let Some(i) = mesh
        .faces
        .iter()
        .position(|f| f.iter().any(|&v| v as usize >= limit))
    {
        return bad(format!(
            "face {i} {:?} refers to a vertex beyond {n}",
            mesh.faces[i]
        ));
    }
    Ok(())
}

pub(super) fn write_ply_body(
    w: &mut dyn Write,
    mesh: &Mesh,
    encoding: PlyEncoding,
) -> std::io::Result<()> {
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        PlyEncoding::BinaryBigEndian => "binary_big_endian",
    };
    let mut h = format!(
        "ply\nformat {format} 1.0\ncomment written by foundobj\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n",
        mesh.vertices.len()
    );
    if mesh.normals.is_some() {
        h.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if mesh.colors.is_some() {
        h.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
        if mesh.alpha.is_some() {
            h.push_str("property uchar alpha\n");
        }
    }
    if !mesh.faces.is_empty() {
        h.push_str(&format!(
            "element face {}\nproperty list uchar int vertex_indices\n",
            mesh.faces.len()
        ));
    }
    h.push_str("end_header\n");
    w.write_all(h.as_bytes())?;

    let normals = mesh.normals.as_deref();
    let colors = mesh.colors.as_deref();
    let alpha = mesh.alpha.as_deref();
    match encoding {
        PlyEncoding::Ascii => {
            use std::fmt::Write as _;
            let mut line = String::with_capacity(128);
            for (i, p) in mesh.vertices.iter().enumerate() {
                line.clear();
                let _ = write!(line, "{} {} {}", p[0], p[1], p[2]);
                if let Some(n) = normals {
                    let _ = write!(line, " {} {} {}", n[i][0], n[i][1], n[i][2]);
                }
                if let Some(c) = colors {
                    let _ = write!(line, " {} {} {}", c[i][0], c[i][1], c[i][2]);
                }
                if let Some(a) = alpha {
                    let _ = write!(line, " {}", a[i]);
                }
                line.push('\n');
                w.write_all(line.as_bytes())?;
            }
            for f in &mesh.faces {
                line.clear();
                let _ = writeln!(line, "3 {} {} {}", f[0], f[1], f[2]);
                w.write_all(line.as_bytes())?;
            }
        }
        PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => {
            let be = encoding == PlyEncoding::BinaryBigEndian;
            let f32b = |v: f32| if be { v.to_be_bytes() } else { v.to_le_bytes() };
            let i32b = |v: i32| if be { v.to_be_bytes() } else { v.to_le_bytes() };
            let mut row = Vec::with_capacity(64);
            for (i, p) in mesh.vertices.iter().enumerate() {
                row.clear();
                for c in p {
                    row.extend_from_slice(&f32b(*c));
                }
                if let Some(n) = normals {
                    for c in n[i] {
                        row.extend_from_slice(&f32b(c));
                    }
                }
                if let Some(c) = colors {
                    row.extend_from_slice(&c[i]);
                }
                if let Some(a) = alpha {
                    row.push(a[i]);
                }
                w.write_all(&row)?;
            }
            for f in &mesh.faces {
                row.clear();
                row.push(3);
                for &v in f {
                    // Checked by `check_mesh`: every index fits an i32.
                    row.extend_from_slice(&i32b(v as i32));
                }
                w.write_all(&row)?;
            }
        }
    }
    Ok(())
}
