//! PLY reading and writing (ASCII, binary little- and big-endian).
//!
//! [`read_ply`] accepts any PLY 1.0 file: header `comment`/`obj_info` lines, elements in any
//! order (unknown elements and properties — scalar or list — are parsed and skipped), and every
//! scalar type under both its classic and its sized name (`char`/`int8`, `uchar`/`uint8`,
//! `short`/`int16`, `ushort`/`uint16`, `int`/`int32`, `uint`/`uint32`, `float`/`float32`,
//! `double`/`float64`).
//!
//! Vertex properties used (all others are skipped):
//! - `x`, `y`, `z` (required, any numeric type, converted to `f32`, must be finite);
//! - `red`, `green`, `blue` and optionally `alpha` (the short names `r`, `g`, `b`, `a` are accepted
//!   too). Colours count only when all three channels are present; alpha only beside them.
//!   `uchar`/`char` values are taken as they are; `float`/`double` values are taken as `[0, 1]`
//!   and scaled by 255, rounded and clamped; `ushort` values are scaled from `0..=65535`; other
//!   integer types are clamped to `0..=255`;
//! - `nx`, `ny`, `nz` → normals (only when all three are present).
//!
//! Faces: the element `face` with a list property `vertex_indices` (or `vertex_index`), any
//! count and index type. Polygons with more than three corners become triangle fans
//! `(0, i, i + 1)`. Other face properties are skipped.
//!
//! Errors are [`Error::Format`] naming the file and the problem; element rows are numbered from 0
//! (`vertex 812 of 1509`), header and ASCII body lines from 1 (`line 25`).
//!
//! Binary bodies are read into memory in one go and decoded with precomputed property offsets;
//! ASCII bodies are split on whitespace without allocating per token.

use std::io::{BufRead, BufWriter, Write};
use std::path::Path;

use crate::atomic::write_atomic;
use crate::{Error, Mesh, Result};

/// Reads a PLY file into a [`Mesh`].
pub fn read_ply(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut cursor = std::io::Cursor::new(bytes.as_slice());
    let header = Header::parse(&mut cursor, path)?;
    let body = &bytes[cursor.position() as usize..];
    decode_body(&header, body, path)
}

/// Reads a PLY stream into a [`Mesh`]; `origin` names the source in errors.
pub fn read_ply_from(mut reader: impl BufRead, origin: &Path) -> Result<Mesh> {
    let header = Header::parse(&mut reader, origin)?;
    let mut body = Vec::new();
    reader
        .read_to_end(&mut body)
        .map_err(|e| Error::io(origin, e))?;
    decode_body(&header, &body, origin)
}

fn decode_body(header: &Header, body: &[u8], origin: &Path) -> Result<Mesh> {
    let plan = Plan::new(header, origin)?;
    match header.format {
        Format::Ascii => {
            let text = AsciiRows::new(body, header.lines, origin);
            decode(header, &plan, text, origin)
        }
        Format::BinaryLittleEndian | Format::BinaryBigEndian => {
            let rows = BinaryRows {
                body,
                pos: 0,
                big_endian: header.format == Format::BinaryBigEndian,
                origin,
            };
            decode(header, &plan, rows, origin)
        }
    }
}

/// The body encoding of a PLY file written by [`write_ply`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// `format ascii 1.0`: one text line per row; floats round-trip exactly.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

/// Writes `mesh` as a PLY file, atomically (a temporary file in the same folder, then renamed).
///
/// Properties written: `x`, `y`, `z` as `float`; `nx`, `ny`, `nz` as `float` when the mesh has
/// normals; `red`, `green`, `blue` (and `alpha`) as `uchar` when it has colours; and, when it
/// has faces, a `face` element with `list uchar int vertex_indices`.
pub fn write_ply(path: &Path, mesh: &Mesh, encoding: PlyEncoding) -> Result<()> {
    check_mesh(mesh, path)?;
    write_atomic(path, |w| write_ply_body(w, mesh, encoding))
}

/// Writes `mesh` as PLY to `writer` (see [`write_ply`] for the properties written).
pub fn write_ply_to(writer: impl Write, mesh: &Mesh, encoding: PlyEncoding) -> Result<()> {
    let origin = Path::new("<PLY stream>");
    check_mesh(mesh, origin)?;
    let mut w = BufWriter::new(writer);
    write_ply_body(&mut w, mesh, encoding).map_err(|e| Error::io(origin, e))?;
    w.flush().map_err(|e| Error::io(origin, e))
}

// ---------------------------------------------------------------------------------------------
// Header

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }

    fn name(self) -> &'static str {
        match self {
            Scalar::I8 => "char",
            Scalar::U8 => "uchar",
            Scalar::I16 => "short",
            Scalar::U16 => "ushort",
            Scalar::I32 => "int",
            Scalar::U32 => "uint",
            Scalar::F32 => "float",
            Scalar::F64 => "double",
        }
    }

    /// Integer range of the type (floats: unbounded).
    fn range(self) -> (i64, i64) {
        match self {
            Scalar::I8 => (i8::MIN as i64, i8::MAX as i64),
            Scalar::U8 => (0, u8::MAX as i64),
            Scalar::I16 => (i16::MIN as i64, i16::MAX as i64),
            Scalar::U16 => (0, u16::MAX as i64),
            Scalar::I32 => (i32::MIN as i64, i32::MAX as i64),
            Scalar::U32 => (0, u32::MAX as i64),
            Scalar::F32 | Scalar::F64 => (i64::MIN, i64::MAX),
        }
    }

    /// Decodes one value from the first `size()` bytes of `b` (the caller checks the length).
    #[inline(always)]
    fn decode(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big_endian {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }

    /// Decodes one value as an integer; `None` for a float that is not an integer.
    #[inline(always)]
    fn decode_int(self, b: &[u8], big_endian: bool) -> Option<i64> {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big_endian {
                    <$t>::from_be_bytes(a) as i64
                } else {
                    <$t>::from_le_bytes(a) as i64
                }
            }};
        }
        Some(match self {
            Scalar::I8 => b[0] as i8 as i64,
            Scalar::U8 => b[0] as i64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 | Scalar::F64 => return float_to_int(self.decode(b, big_endian)),
        })
    }

    /// Parses one ASCII token as a value of this type.
    fn parse_token(self, tok: &str) -> Option<f64> {
        match self {
            Scalar::F32 => tok.parse::<f32>().ok().map(f64::from),
            Scalar::F64 => tok.parse::<f64>().ok(),
            _ => {
                let v = tok.parse::<i64>().ok()?;
                let (lo, hi) = self.range();
                (lo..=hi).contains(&v).then_some(v as f64)
            }
        }
    }
}

#[derive(Debug, Clone)]
enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: PropKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

impl Element {
    /// Row size in bytes when every property is a scalar.
    fn fixed_stride(&self) -> Option<usize> {
        self.props
            .iter()
            .map(|p| match p.kind {
                PropKind::Scalar(t) => Some(t.size()),
                PropKind::List { .. } => None,
            })
            .sum()
    }
}

#[derive(Debug)]
struct Header {
    format: Format,
    elements: Vec<Element>,
    /// Number of header lines (the body's first line is `lines + 1`).
    lines: usize,
}

impl Header {
    fn parse(reader: &mut impl BufRead, origin: &Path) -> Result<Header> {
        let err = |line: usize, msg: String| Error::format(origin, format!("line {line}: {msg}"));
        let mut buf = Vec::new();
        let mut line_no = 0usize;
        let mut format = None;
        let mut elements: Vec<Element> = Vec::new();
        loop {
            buf.clear();
            let n = reader
                .read_until(b'\n', &mut buf)
                .map_err(|e| Error::io(origin, e))?;
            line_no += 1;
            if n == 0 {
                return Err(if line_no == 1 {
                    Error::format(origin, "not a PLY file: the file is empty")
                } else {
                    Error::format(origin, "PLY header has no end_header line")
                });
            }
            let Ok(text) = std::str::from_utf8(&buf) else {
                return Err(if line_no == 1 {
                    Error::format(origin, "not a PLY file: the first line is not \"ply\"")
                } else {
                    err(line_no, "header line is not text".into())
                });
            };
            let text = text.trim_end_matches(['\n', '\r']);
            if line_no == 1 {
                if text.trim_end() != "ply" {
                    return Err(Error::format(
                        origin,
                        format!(
                            "not a PLY file: the first line is {:?}, expected \"ply\"",
                            shorten(text)
                        ),
                    ));
                }
                continue;
            }
            let mut words = text.split_ascii_whitespace();
            let Some(keyword) = words.next() else {
                continue; // blank header line
            };
            match keyword {
                "comment" | "obj_info" => {}
                "format" => {
                    let name = words.next().unwrap_or("");
                    let version = words.next().unwrap_or("");
                    let f = match name {
                        "ascii" => Format::Ascii,
                        "binary_little_endian" => Format::BinaryLittleEndian,
                        "binary_big_endian" => Format::BinaryBigEndian,
                        _ => return Err(err(line_no, format!("unknown PLY format {name:?}"))),
                    };
                    if version != "1.0" && version != "1" {
                        return Err(err(
                            line_no,
                            format!("unsupported PLY version {version:?} (expected 1.0)"),
                        ));
                    }
                    if format.is_some() {
                        return Err(err(line_no, "second format line".into()));
                    }
                    format = Some(f);
                }
                "element" => {
                    let (Some(name), Some(count), None) =
                        (words.next(), words.next(), words.next())
                    else {
                        return Err(err(
                            line_no,
                            format!("expected \"element <name> <count>\", found {text:?}"),
                        ));
                    };
                    let count = count.parse::<usize>().map_err(|_| {
                        err(
                            line_no,
                            format!(
                                "element {name}: count {count:?} is not a non-negative integer"
                            ),
                        )
                    })?;
                    if elements.iter().any(|e| e.name == name) {
                        return Err(err(line_no, format!("element {name} declared twice")));
                    }
                    elements.push(Element {
                        name: name.to_string(),
                        count,
                        props: Vec::new(),
                    });
                }
                "property" => {
                    let Some(element) = elements.last_mut() else {
                        return Err(err(line_no, "property before any element".into()));
                    };
                    let words: Vec<&str> = words.collect();
                    let ty = |t: &str, prop: &str| {
                        Scalar::parse(t).ok_or_else(|| {
                            err(
                                line_no,
                                format!(
                                    "unknown property type {t:?} for property {prop} of element {}",
                                    element.name
                                ),
                            )
                        })
                    };
                    let (name, kind) = match words.as_slice() {
                        ["list", count, item, name] => (
                            *name,
                            PropKind::List {
                                count: ty(count, name)?,
                                item: ty(item, name)?,
                            },
                        ),
                        [t, name] if *t != "list" => (*name, PropKind::Scalar(ty(t, name)?)),
                        _ => {
                            return Err(err(
                                line_no,
                                format!(
                                    "expected \"property <type> <name>\" or \"property list \
                                     <count type> <item type> <name>\", found {text:?}"
                                ),
                            ));
                        }
                    };
                    if let PropKind::List { count, .. } = kind
                        && count.is_float()
                    {
                        return Err(err(
                            line_no,
                            format!(
                                "list property {name} of element {}: count type {} is not an \
                                 integer type",
                                element.name,
                                count.name()
                            ),
                        ));
                    }
                    if element.props.iter().any(|p| p.name == name) {
                        return Err(err(
                            line_no,
                            format!("property {name} of element {} declared twice", element.name),
                        ));
                    }
                    element.props.push(Property {
                        name: name.to_string(),
                        kind,
                    });
                }
                "end_header" => break,
                other => {
                    return Err(err(line_no, format!("unknown header keyword {other:?}")));
                }
            }
        }
        let Some(format) = format else {
            return Err(Error::format(origin, "PLY header has no format line"));
        };
        Ok(Header {
            format,
            elements,
            lines: line_no,
        })
    }
}

/// `v` as an integer, when it is one (and exactly representable).
fn float_to_int(v: f64) -> Option<i64> {
    (v.fract() == 0.0 && v.abs() <= 9.0e15).then_some(v as i64)
}

fn shorten(s: &str) -> String {
    s.chars().take(40).collect()
}

// ---------------------------------------------------------------------------------------------
// What to extract from each element

/// Where a vertex property's value goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    X,
    Y,
    Z,
    R,
    G,
    B,
    A,
    Nx,
    Ny,
    Nz,
    Skip,
}

const ROLES: usize = 10;

#[derive(Debug)]
struct VertexPlan {
    /// Role of every property, in property order.
    roles: Vec<Role>,
    /// Type of the colour channels (R, G, B, A), for scaling.
    colour_types: [Scalar; 4],
    colours: bool,
    alpha: bool,
    normals: bool,
}

#[derive(Debug)]
enum ElementPlan {
    Vertex(VertexPlan),
    /// Face element; the index of the vertex-index list property.
    Face(usize),
    Skip,
}

struct Plan {
    elements: Vec<ElementPlan>,
    num_vertices: usize,
}

impl Plan {
    fn new(header: &Header, origin: &Path) -> Result<Plan> {
        let Some(vertex) = header.elements.iter().find(|e| e.name == "vertex") else {
            return Err(Error::format(
                origin,
                "PLY header declares no vertex element",
            ));
        };
        let mut elements = Vec::with_capacity(header.elements.len());
        for el in &header.elements {
            elements.push(match el.name.as_str() {
                "vertex" => ElementPlan::Vertex(VertexPlan::new(el, origin)?),
                "face" => {
                    let Some(i) = el.props.iter().position(|p| {
                        matches!(p.kind, PropKind::List { .. })
                            && (p.name == "vertex_indices" || p.name == "vertex_index")
                    }) else {
                        return Err(Error::format(
                            origin,
                            "element face has no list property vertex_indices (or vertex_index)",
                        ));
                    };
                    ElementPlan::Face(i)
                }
                _ => ElementPlan::Skip,
            });
        }
        Ok(Plan {
            elements,
            num_vertices: vertex.count,
        })
    }
}

impl VertexPlan {
    fn new(el: &Element, origin: &Path) -> Result<VertexPlan> {
        let mut roles = Vec::with_capacity(el.props.len());
        let mut types: [Option<Scalar>; ROLES] = [None; ROLES];
        for p in &el.props {
            let role = match p.name.as_str() {
                "x" => Role::X,
                "y" => Role::Y,
                "z" => Role::Z,
                "red" | "r" => Role::R,
                "green" | "g" => Role::G,
                "blue" | "b" => Role::B,
                "alpha" | "a" => Role::A,
                "nx" => Role::Nx,
                "ny" => Role::Ny,
                "nz" => Role::Nz,
                _ => Role::Skip,
            };
            let role = match (role, &p.kind) {
                (Role::Skip, _) => Role::Skip,
                (r, PropKind::Scalar(t)) => {
                    if types[r as usize].is_some() {
                        return Err(Error::format(
                            origin,
                            format!(
                                "element vertex: property {} duplicates another name for the \
                                 same value",
                                p.name
                            ),
                        ));
                    }
                    types[r as usize] = Some(*t);
                    r
                }
                (_, PropKind::List { .. }) => {
                    if matches!(role, Role::X | Role::Y | Role::Z) {
                        return Err(Error::format(
                            origin,
                            format!(
                                "element vertex: property {} is a list, expected a scalar",
                                p.name
                            ),
                        ));
                    }
                    Role::Skip
                }
            };
            roles.push(role);
        }
        for (r, name) in [(Role::X, "x"), (Role::Y, "y"), (Role::Z, "z")] {
            if types[r as usize].is_none() {
                return Err(Error::format(
                    origin,
                    format!("element vertex has no property {name}"),
                ));
            }
        }
        let has = |r: Role| types[r as usize].is_some();
        let colours = has(Role::R) && has(Role::G) && has(Role::B);
        let alpha = colours && has(Role::A);
        let normals = has(Role::Nx) && has(Role::Ny) && has(Role::Nz);
        // Properties whose value is not used become Skip, so they cost nothing.
        for r in &mut roles {
            let used = match r {
                Role::R | Role::G | Role::B => colours,
                Role::A => alpha,
                Role::Nx | Role::Ny | Role::Nz => normals,
                _ => true,
            };
            if !used {
                *r = Role::Skip;
            }
        }
        let t = |r: Role| types[r as usize].unwrap_or(Scalar::U8);
        Ok(VertexPlan {
            roles,
            colour_types: [t(Role::R), t(Role::G), t(Role::B), t(Role::A)],
            colours,
            alpha,
            normals,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Row sources

/// A stream of element rows, value by value.
trait Rows {
    /// Starts row `row` of `el`.
    fn begin_row(&mut self, el: &Element, row: usize) -> Result<()>;
    /// The next scalar value of the current row, of type `ty`.
    fn value(&mut self, ty: Scalar, el: &Element, row: usize, prop: &str) -> Result<f64>;
    /// The next value of the current row as an integer (`None`: a float that is not one).
    fn int_value(
        &mut self,
        ty: Scalar,
        el: &Element,
        row: usize,
        prop: &str,
    ) -> Result<Option<i64>> {
        Ok(float_to_int(self.value(ty, el, row, prop)?))
    }
    /// Ends the current row.
    fn end_row(&mut self, el: &Element, row: usize) -> Result<()>;
    /// Decodes the whole fixed-stride element `el` by calling `f` on every row's values, when the
    /// source can do so faster than value by value. Returns `false` when it cannot.
    fn fixed_rows<F: FnMut(usize, &[u8], bool) -> Result<()>>(
        &mut self,
        _el: &Element,
        _stride: usize,
        _f: F,
    ) -> Result<bool> {
        Ok(false)
    }
    /// Decodes the face element `el` whose only property is the vertex-index list, when the
    /// source can do so faster than value by value. Returns `false` when it cannot.
    fn faces_fast(
        &mut self,
        _el: &Element,
        _count: Scalar,
        _item: Scalar,
        _num_vertices: usize,
        _faces: &mut Vec<[u32; 3]>,
    ) -> Result<bool> {
        Ok(false)
    }
    /// Called after the last element: checks for trailing data.
    fn finish(&mut self) -> Result<()>;
    /// The file named in errors.
    fn origin(&self) -> &Path;
    /// An upper bound on the number of rows left in the body (every row takes at least one
    /// byte), so that a header's count cannot make us allocate more than the file holds.
    fn max_rows(&self) -> usize;
}

struct BinaryRows<'a> {
    body: &'a [u8],
    pos: usize,
    big_endian: bool,
    origin: &'a Path,
}

impl BinaryRows<'_> {
    fn truncated(&self, el: &Element, row: usize) -> Error {
        Error::format(
            self.origin,
            format!(
                "truncated: {} {row} of {} ends past the end of the file (body has {} bytes)",
                el.name,
                el.count,
                self.body.len()
            ),
        )
    }
}

impl Rows for BinaryRows<'_> {
    fn origin(&self) -> &Path {
        self.origin
    }

    fn max_rows(&self) -> usize {
        self.body.len() - self.pos
    }

    fn begin_row(&mut self, _el: &Element, _row: usize) -> Result<()> {
        Ok(())
    }

    #[inline(always)]
    fn int_value(
        &mut self,
        ty: Scalar,
        el: &Element,
        row: usize,
        _prop: &str,
    ) -> Result<Option<i64>> {
        let n = ty.size();
        match self.body.get(self.pos..self.pos + n) {
            Some(b) => {
                self.pos += n;
                Ok(ty.decode_int(b, self.big_endian))
            }
            None => Err(self.truncated(el, row)),
        }
    }

    #[inline(always)]
    fn value(&mut self, ty: Scalar, el: &Element, row: usize, _prop: &str) -> Result<f64> {
        let n = ty.size();
        match self.body.get(self.pos..self.pos + n) {
            Some(b) => {
                self.pos += n;
                Ok(ty.decode(b, self.big_endian))
            }
            None => Err(self.truncated(el, row)),
        }
    }

    fn end_row(&mut self, _el: &Element, _row: usize) -> Result<()> {
        Ok(())
    }

    fn fixed_rows<F: FnMut(usize, &[u8], bool) -> Result<()>>(
        &mut self,
        el: &Element,
        stride: usize,
        mut f: F,
    ) -> Result<bool> {
        if stride == 0 {
            // Only elements without properties, which `skip_element` handles itself.
            return Ok(false);
        }
        let rest = &self.body[self.pos..];
        let available = rest.len() / stride;
        if available < el.count {
            return Err(self.truncated(el, available));
        }
        let len = stride * el.count;
        for (i, row) in rest[..len].chunks_exact(stride).enumerate() {
            f(i, row, self.big_endian)?;
        }
        self.pos += len;
        Ok(true)
    }

    fn faces_fast(
        &mut self,
        el: &Element,
        count: Scalar,
        item: Scalar,
        num_vertices: usize,
        faces: &mut Vec<[u32; 3]>,
    ) -> Result<bool> {
        let (body, be, origin) = (self.body, self.big_endian, self.origin);
        let (cs, is) = (count.size(), item.size());
        let mut pos = self.pos;
        let mut corners: Vec<u32> = Vec::with_capacity(8);
        for row in 0..el.count {
            let Some(cb) = body.get(pos..pos + cs) else {
                return Err(self.truncated(el, row));
            };
            let n = match count.decode_int(cb, be) {
                Some(n) if n >= 0 => n as usize,
                n => return Err(negative_length(origin, el, row, n)),
            };
            pos += cs;
            let Some(ib) = n
                .checked_mul(is)
                .and_then(|len| body.get(pos..pos.checked_add(len)?))
            else {
                return Err(self.truncated(el, row));
            };
            pos += n * is;
            if n == 3 {
                let a = corner(item.decode_int(ib, be), row, num_vertices, origin)?;
                let b = corner(item.decode_int(&ib[is..], be), row, num_vertices, origin)?;
                let c = corner(
                    item.decode_int(&ib[2 * is..], be),
                    row,
                    num_vertices,
                    origin,
                )?;
                faces.push([a, b, c]);
            } else {
                corners.clear();
                for v in ib.chunks_exact(is) {
                    corners.push(corner(item.decode_int(v, be), row, num_vertices, origin)?);
                }
                fan(&corners, row, faces, origin)?;
            }
        }
        self.pos = pos;
        Ok(true)
    }

    fn finish(&mut self) -> Result<()> {
        if self.pos < self.body.len() {
            tracing::debug!(
                file = %self.origin.display(),
                bytes = self.body.len() - self.pos,
                "ignoring trailing bytes after the last PLY element"
            );
        }
        Ok(())
    }
}

struct AsciiRows<'a> {
    body: &'a [u8],
    /// Byte position of the next unread line.
    pos: usize,
    /// 1-based number of the current line in the file.
    line: usize,
    /// Tokens of the current line.
    tokens: std::str::SplitAsciiWhitespace<'a>,
    origin: &'a Path,
}

impl<'a> AsciiRows<'a> {
    fn new(body: &'a [u8], header_lines: usize, origin: &'a Path) -> Self {
        AsciiRows {
            body,
            pos: 0,
            line: header_lines,
            tokens: "".split_ascii_whitespace(),
            origin,
        }
    }

    /// The next non-blank line, or `None` at the end of the body.
    fn next_line(&mut self) -> Result<Option<&'a str>> {
        while self.pos < self.body.len() {
            let rest = &self.body[self.pos..];
            let end = rest.iter().position(|&b| b == b'\n');
            let raw = &rest[..end.unwrap_or(rest.len())];
            self.pos += end.map_or(rest.len(), |e| e + 1);
            self.line += 1;
            let text = std::str::from_utf8(raw).map_err(|_| {
                Error::format(self.origin, format!("line {}: not ASCII text", self.line))
            })?;
            if !text.trim_ascii().is_empty() {
                return Ok(Some(text));
            }
        }
        Ok(None)
    }
}

impl Rows for AsciiRows<'_> {
    fn origin(&self) -> &Path {
        self.origin
    }

    fn max_rows(&self) -> usize {
        // A row is at least one character and a newline.
        (self.body.len() - self.pos).div_ceil(2)
    }

    fn begin_row(&mut self, el: &Element, row: usize) -> Result<()> {
        match self.next_line()? {
            Some(text) => {
                self.tokens = text.split_ascii_whitespace();
                Ok(())
            }
            None => Err(Error::format(
                self.origin,
                format!(
                    "the header declares {} {} rows but the file ends after {row} \
                     (at line {})",
                    el.count, el.name, self.line
                ),
            )),
        }
    }

    fn value(&mut self, ty: Scalar, el: &Element, row: usize, prop: &str) -> Result<f64> {
        let Some(tok) = self.tokens.next() else {
            return Err(Error::format(
                self.origin,
                format!(
                    "{} {row} (line {}): too few values, the line ends before property {prop}",
                    el.name, self.line
                ),
            ));
        };
        ty.parse_token(tok).ok_or_else(|| {
            Error::format(
                self.origin,
                format!(
                    "{} {row} (line {}): property {prop}: {:?} is not a valid {} value",
                    el.name,
                    self.line,
                    shorten(tok),
                    ty.name()
                ),
            )
        })
    }

    fn end_row(&mut self, el: &Element, row: usize) -> Result<()> {
        match self.tokens.next() {
            None => Ok(()),
            Some(tok) => Err(Error::format(
                self.origin,
                format!(
                    "{} {row} (line {}): too many values (unexpected {:?} after the last property)",
                    el.name,
                    self.line,
                    shorten(tok)
                ),
            )),
        }
    }

    fn finish(&mut self) -> Result<()> {
        match self.next_line()? {
            None => Ok(()),
            Some(_) => Err(Error::format(
                self.origin,
                format!(
                    "line {}: data after the last element (the body has more rows than the \
                     header declares)",
                    self.line
                ),
            )),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Decoding

fn decode<R: Rows>(header: &Header, plan: &Plan, mut rows: R, origin: &Path) -> Result<Mesh> {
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
fn colour(v: f64, ty: Scalar) -> u8 {
    let scaled = match ty {
        Scalar::F32 | Scalar::F64 => (v * 255.0).round(),
        Scalar::U16 => (v / 257.0).round(),
        _ => v,
    };
    // `as` saturates (and maps NaN to 0).
    scaled.clamp(0.0, 255.0) as u8
}

fn read_vertices<R: Rows>(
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

fn list_len<R: Rows>(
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

fn negative_length(origin: &Path, el: &Element, row: usize, n: Option<i64>) -> Error {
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
fn corner(v: Option<i64>, row: usize, num_vertices: usize, origin: &Path) -> Result<u32> {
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
fn fan(corners: &[u32], row: usize, faces: &mut Vec<[u32; 3]>, origin: &Path) -> Result<()> {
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

fn skip_list<R: Rows>(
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

fn skip_element<R: Rows>(rows: &mut R, el: &Element) -> Result<()> {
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

fn read_faces<R: Rows>(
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

// ---------------------------------------------------------------------------------------------
// Writing

fn check_mesh(mesh: &Mesh, origin: &Path) -> Result<()> {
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

fn write_ply_body(w: &mut dyn Write, mesh: &Mesh, encoding: PlyEncoding) -> std::io::Result<()> {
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
