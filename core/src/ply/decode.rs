//! Decoding the rows into a mesh: vertices, colours, faces (fans), skipped elements.

use super::*;

pub(super) fn decode<R: Rows>(
    header: &Header,
    plan: &Plan,
    mut rows: R,
    origin: &Path,
) -> Result<Mesh> {
    let mut mesh = Mesh::default();
    for (el, ep) in header.elements.iter().zip(&plan.elements) {
        match ep {
            ElementPlan::Vertex(vp) => read_vertices(&mut rows, el, vp, &mut mesh, origin)?,
            ElementPlan::Face(list) => {
                read_faces(&mut rows, el, *list, plan.num_vertices, &mut mesh, origin)?
            }
            ElementPlan::Skip => skip_element(&mut rows, el)?,
        }
    }
    rows.finish()?;
    Ok(mesh)
}

#[inline]
pub(super) fn colour(v: f64, ty: Scalar) -> u8 {
    let scaled = match ty {
        Scalar::F32 | Scalar::F64 => (v * 255.0).round(),
        Scalar::U16 => (v / 257.0).round(),
        _ => v,
    };
    // `as` saturates (and maps NaN to 0).
    scaled.clamp(0.0, 255.0) as u8
}

pub(super) fn read_vertices<R: Rows>(
    rows: &mut R,
    el: &Element,
    vp: &VertexPlan,
    mesh: &mut Mesh,
    origin: &Path,
) -> Result<()> {
    // Don't trust the header's count for the allocation.
    let cap = el.count.min(rows.max_rows());
    let mut vertices = Vec::with_capacity(cap);
    let mut colors = vp.colours.then(|| Vec::with_capacity(cap));
    let mut alpha = vp.alpha.then(|| Vec::with_capacity(cap));
    let mut normals = vp.normals.then(|| Vec::with_capacity(cap));

    let mut push = |row: usize, v: &[f64; ROLES]| -> Result<()> {
        let p = [v[0] as f32, v[1] as f32, v[2] as f32];
        if !p.iter().all(|c| c.is_finite()) {
            return Err(Error::format(
                origin,
                format!("vertex {row} has a non-finite coordinate {p:?}"),
            ));
        }
        vertices.push(p);
        if let Some(c) = &mut colors {
            let t = &vp.colour_types;
            c.push([colour(v[3], t[0]), colour(v[4], t[1]), colour(v[5], t[2])]);
        }
        if let Some(a) = &mut alpha {
            a.push(colour(v[6], vp.colour_types[3]));
        }
        if let Some(n) = &mut normals {
            n.push([v[7] as f32, v[8] as f32, v[9] as f32]);
        }
        Ok(())
    };

    let fast = match el.fixed_stride() {
        Some(stride) => {
            // Precomputed (offset, type, role) of every used property.
            let mut columns = Vec::new();
            let mut off = 0;
            for (p, &role) in el.props.iter().zip(&vp.roles) {
                if let PropKind::Scalar(t) = p.kind {
                    if role != Role::Skip {
                        columns.push((off, t, role as usize));
                    }
                    off += t.size();
                }
            }
            rows.fixed_rows(el, stride, |row, bytes, be| {
                let mut v = [0f64; ROLES];
                for &(off, t, r) in &columns {
                    v[r] = t.decode(&bytes[off..], be);
                }
                push(row, &v)
            })?
        }
        None => false,
    };
    if !fast {
        for row in 0..el.count {
            rows.begin_row(el, row)?;
            let mut v = [0f64; ROLES];
            for (p, &role) in el.props.iter().zip(&vp.roles) {
                match p.kind {
                    PropKind::Scalar(t) => {
                        let x = rows.value(t, el, row, &p.name)?;
                        if role != Role::Skip {
                            v[role as usize] = x;
                        }
                    }
                    PropKind::List { count, item } => {
                        skip_list(rows, count, item, el, row, &p.name)?;
                    }
                }
            }
            rows.end_row(el, row)?;
            push(row, &v)?;
        }
    }
    mesh.vertices = vertices;
    mesh.colors = colors;
    mesh.alpha = alpha;
    mesh.normals = normals;
    Ok(())
}

pub(super) fn list_len<R: Rows>(
    rows: &mut R,
    count: Scalar,
    el: &Element,
    row: usize,
    prop: &str,
) -> Result<usize> {
    // Integer count types only (checked in the header), so the value is an integer.
    match rows.int_value(count, el, row, prop)? {
        Some(n) if n >= 0 => Ok(n as usize),
        n => Err(negative_length(rows.origin(), el, row, n)),
    }
}

pub(super) fn negative_length(origin: &Path, el: &Element, row: usize, n: Option<i64>) -> Error {
    Error::format(
        origin,
        format!(
            "{} {row}: list length {} is negative",
            el.name,
            n.unwrap_or(-1)
        ),
    )
}

/// Checks one vertex index of face `row`.
#[inline(always)]
pub(super) fn corner(
    v: Option<i64>,
    row: usize,
    num_vertices: usize,
    origin: &Path,
) -> Result<u32> {
    match v {
        Some(v) if v >= 0 && (v as u64) < num_vertices as u64 => Ok(v as u32),
        Some(v) => Err(Error::format(
            origin,
            format!("face {row}: vertex index {v} is out of range 0..{num_vertices}"),
        )),
        None => Err(Error::format(
            origin,
            format!("face {row}: a vertex index is not an integer"),
        )),
    }
}

/// Appends polygon `corners` (face `row`) as a triangle fan.
pub(super) fn fan(
    corners: &[u32],
    row: usize,
    faces: &mut Vec<[u32; 3]>,
    origin: &Path,
) -> Result<()> {
    let n = corners.len();
    if n < 3 {
        return Err(Error::format(
            origin,
            format!("face {row} has {n} corners, at least 3 are needed"),
        ));
    }
    for i in 1..n - 1 {
        faces.push([corners[0], corners[i], corners[i + 1]]);
    }
    Ok(())
}

pub(super) fn skip_list<R: Rows>(
    rows: &mut R,
    count: Scalar,
    item: Scalar,
    el: &Element,
    row: usize,
    prop: &str,
) -> Result<()> {
    let n = list_len(rows, count, el, row, prop)?;
    for _ in 0..n {
        rows.value(item, el, row, prop)?;
    }
    Ok(())
}

pub(super) fn skip_element<R: Rows>(rows: &mut R, el: &Element) -> Result<()> {
    if el.props.is_empty() {
        // Rows without properties take no bytes (binary) or are blank lines (ASCII, skipped).
        return Ok(());
    }
    if let Some(stride) = el.fixed_stride()
        && rows.fixed_rows(el, stride, |_, _, _| Ok(()))?
    {
        return Ok(());
    }
    for row in 0..el.count {
        rows.begin_row(el, row)?;
        for p in &el.props {
            match p.kind {
                PropKind::Scalar(t) => {
                    rows.value(t, el, row, &p.name)?;
                }
                PropKind::List { count, item } => skip_list(rows, count, item, el, row, &p.name)?,
            }
        }
        rows.end_row(el, row)?;
    }
    Ok(())
}

pub(super) fn read_faces<R: Rows>(
    rows: &mut R,
    el: &Element,
    list: usize,
    num_vertices: usize,
    mesh: &mut Mesh,
    origin: &Path,
) -> Result<()> {
    let mut faces = Vec::with_capacity(el.count.min(rows.max_rows()));
    if let [only] = el.props.as_slice()
        && let PropKind::List { count, item } = only.kind
        && rows.faces_fast(el, count, item, num_vertices, &mut faces)?
    {
        mesh.faces = faces;
        return Ok(());
    }
    let mut corners: Vec<u32> = Vec::with_capacity(8);
    for row in 0..el.count {
        rows.begin_row(el, row)?;
        for (pi, p) in el.props.iter().enumerate() {
            match p.kind {
                PropKind::Scalar(t) => {
                    rows.value(t, el, row, &p.name)?;
                }
                PropKind::List { count, item } if pi == list => {
                    let n = list_len(rows, count, el, row, &p.name)?;
                    corners.clear();
                    for _ in 0..n {
                        let v = rows.int_value(item, el, row, &p.name)?;
                        corners.push(corner(v, row, num_vertices, origin)?);
                    }
                    fan(&corners, row, &mut faces, origin)?;
                }
                PropKind::List { count, item } => skip_list(rows, count, item, el, row, &p.name)?,
            }
        }
        rows.end_row(el, row)?;
    }
    mesh.faces = faces;
    Ok(())
}
