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

mod decode;
mod header;
mod plan;
mod rows;
mod write;

use decode::*;
use header::*;
use plan::*;
use rows::*;
use write::*;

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
