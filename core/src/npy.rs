//! NumPy `.npy` arrays (through `npyz`), widened to the types the importers need.

use std::io::{BufReader, Chain, Cursor, Read};
use std::path::Path;

use npyz::{DType, NpyFile, Order, TypeChar};

use crate::{Error, Result};

/// A C-order array read from an `.npy` file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray<T> {
    /// Dimensions, slowest first.
    pub shape: Vec<usize>,
    /// Elements in C order.
    pub data: Vec<T>,
}

/// An opened `.npy` stream (its checked header, then the rest) with its element type code,
/// element size and shape.
type OpenNpy<R> = (
    NpyFile<Chain<Cursor<Vec<u8>>, R>>,
    TypeChar,
    u64,
    Vec<usize>,
);

/// Longest header accepted (numpy's own `max_header_size` default).
const MAX_HEADER_BYTES: usize = 10_000;

/// Reads the preamble and header of an `.npy` stream and checks that the header is one plain
/// dictionary: at most one `{` and one `(`, no `[` (a structured dtype, refused anyway). npyz
/// parses headers with a backtracking grammar whose time grows exponentially with bracket
/// nesting (a 118-byte header took over 10 s). Returns the bytes read, for npyz to parse.
fn checked_header<R: Read>(reader: &mut R, path: &Path) -> Result<Vec<u8>> {
    let bad = |m: String| Error::format(path, format!("not a readable .npy file: {m}"));
    let mut head = vec![0u8; 8];
    reader
        .read_exact(&mut head)
        .map_err(|e| bad(format!("preamble: {e}")))?;
    if &head[..6] != b"\x93NUMPY" {
        return Err(bad("no \\x93NUMPY magic".into()));
    }
    let width = match head[6] {
        1 => 2,
        2 | 3 => 4,
        v => return Err(bad(format!("format version {v} (1, 2 or 3 expected)"))),
    };
    let mut len = [0u8; 4];
    reader
        .read_exact(&mut len[..width])
        .map_err(|e| bad(format!("preamble: {e}")))?;
    head.extend_from_slice(&len[..width]);
    let len = u32::from_le_bytes(len) as usize;
    if len > MAX_HEADER_BYTES {
        return Err(bad(format!(
            "header of {len} bytes (at most {MAX_HEADER_BYTES})"
        )));
    }
    let start = head.len();
    head.resize(start + len, 0);
    reader
        .read_exact(&mut head[start..])
        .map_err(|e| bad(format!("header: {e}")))?;
    let count = |c: u8| head[start..].iter().filter(|&&b| b == c).count();
    if count(b'[') > 0 {
        return Err(bad("unsupported structured dtype".into()));
    }
    if count(b'{') > 1 || count(b'(') > 1 {
        return Err(bad(
            "header nests brackets; expected one {'descr', 'fortran_order', 'shape'} dictionary"
                .into(),
        ));
    }
    Ok(head)
}

fn open<R: Read>(mut reader: R, path: &Path) -> Result<OpenNpy<R>> {
    let head = checked_header(&mut reader, path)?;
    let npy = NpyFile::new(Cursor::new(head).chain(reader))
        .map_err(|e| Error::format(path, format!("not a readable .npy file: {e}")))?;
    if npy.order() == Order::Fortran && npy.shape().len() > 1 {
        return Err(Error::format(
            path,
            "Fortran-order arrays are not supported; save with C order",
        ));
    }
    let (tc, size) = match npy.dtype() {
        DType::Plain(ts) => (ts.type_char(), ts.size_field()),
        other => {
            return Err(Error::format(
                path,
                format!("unsupported structured dtype {}", other.descr()),
            ));
        }
    };
    let shape = npy.shape().iter().map(|&d| d as usize).collect();
    Ok((npy, tc, size, shape))
}

fn open_file(path: &Path) -> Result<BufReader<std::fs::File>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(BufReader::new(file))
}

fn read_err(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::format(path, format!("array data: {e}"))
}

/// Reads a floating-point (f4, f8) or integer array as `f32`.
pub fn read_f32(path: &Path) -> Result<NpyArray<f32>> {
    read_f32_from(open_file(path)?, path)
}

/// [`read_f32`] on a stream holding an `.npy` file; `path` names it in errors.
pub fn read_f32_from(reader: impl Read, path: &Path) -> Result<NpyArray<f32>> {
    let (npy, tc, size, shape) = open(reader, path)?;
    let err = read_err(path);
    let data: Vec<f32> = match (tc, size) {
        (TypeChar::Float, 4) => npy.into_vec::<f32>().map_err(err)?,
        (TypeChar::Float, 8) => npy
            .into_vec::<f64>()
            .map_err(err)?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        (TypeChar::Int | TypeChar::Uint, _) => integers(npy, tc, size, path)?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        _ => {
            return Err(Error::format(
                path,
                format!("dtype {tc:?}{size} is not a float array"),
            ));
        }
    };
    Ok(NpyArray { shape, data })
}

/// Reads an integer or boolean array as `i64`.
pub fn read_i64(path: &Path) -> Result<NpyArray<i64>> {
    read_i64_from(open_file(path)?, path)
}

/// [`read_i64`] on a stream holding an `.npy` file; `path` names it in errors.
pub fn read_i64_from(reader: impl Read, path: &Path) -> Result<NpyArray<i64>> {
    let (npy, tc, size, shape) = open(reader, path)?;
    let data = integers(npy, tc, size, path)?;
    Ok(NpyArray { shape, data })
}

/// The elements of an integer or boolean array, widened to `i64`.
fn integers<R: Read>(npy: NpyFile<R>, tc: TypeChar, size: u64, path: &Path) -> Result<Vec<i64>> {
    let err = read_err(path);
    let data: Vec<i64> = match (tc, size) {
        (TypeChar::Int, 1) => npy
            .into_vec::<i8>()
            .map_err(err)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Int, 2) => npy
            .into_vec::<i16>()
            .map_err(err)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Int, 4) => npy
            .into_vec::<i32>()
            .map_err(err)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Int, 8) => npy.into_vec::<i64>().map_err(err)?,
        (TypeChar::Uint, 1) => npy
            .into_vec::<u8>()
            .map_err(err)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Uint, 2) => npy
            .into_vec::<u16>()
            .map_err(err)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Uint, 4) => npy
            .into_vec::<u32>()
            .map_err(err)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Uint, 8) => npy
            .into_vec::<u64>()
            .map_err(err)?
            .into_iter()
            .map(|v| {
                i64::try_from(v).map_err(|_| Error::format(path, format!("value {v} exceeds i64")))
            })
            .collect::<Result<_>>()?,
        (TypeChar::Bool, _) => npy
            .into_vec::<bool>()
            .map_err(err)?
            .into_iter()
            .map(i64::from)
            .collect(),
        _ => {
            return Err(Error::format(
                path,
                format!("dtype {tc:?}{size} is not an integer array"),
            ));
        }
    };
    Ok(data)
}

/// Writes a little-endian float32 array of `shape` (C order) to `path`.
pub fn write_f32(path: &Path, shape: &[u64], data: &[f32]) -> Result<()> {
    let expected: u64 = shape.iter().product();
    if expected != data.len() as u64 {
        return Err(Error::invalid(format!(
            "{}: shape {shape:?} holds {expected} values, got {}",
            path.display(),
            data.len()
        )));
    }
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut out = std::io::BufWriter::new(file);
    use npyz::WriterBuilder;
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut out)
        .begin_nd()
        .map_err(|e| Error::io(path, e))?;
    writer
        .extend(data.iter().copied())
        .map_err(|e| Error::io(path, e))?;
    writer.finish().map_err(|e| Error::io(path, e))?;
    std::io::Write::flush(&mut out).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    use npyz::WriterBuilder;

    fn write<T: npyz::Serialize + npyz::AutoSerialize + Copy>(
        path: &Path,
        shape: &[u64],
        data: &[T],
    ) {
        let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut out)
            .begin_nd()
            .unwrap()
            .extend(data.iter().copied())
            .unwrap();
    }

    #[test]
    fn reads_and_widens() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        write(&p, &[2, 3], &[1.5f64, 2.0, 3.0, 4.0, 5.0, 6.25]);
        let a = read_f32(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, vec![1.5, 2.0, 3.0, 4.0, 5.0, 6.25]);
        write(&p, &[3], &[-1i32, 0, 7]);
        assert_eq!(read_i64(&p).unwrap().data, vec![-1, 0, 7]);
        std::fs::write(&p, b"not numpy").unwrap();
        let err = read_f32(&p).unwrap_err().to_string();
        assert!(err.contains("a.npy") && err.contains("npy"), "{err}");
    }

    /// Found by the `importers` fuzz target: npyz took over 10 s on this 118-byte header of
    /// nested brackets; it is now refused before npyz parses it.
    #[test]
    fn a_header_of_nested_brackets_is_refused_before_npyz_parses_it() {
        let bytes = b"\x93NUMPY\x01\x00v\x00{{{{{{{{{{{{{{{{{'descr': '|u2', 'fortran_ordee': (2, 2, {'descr': '|u2', 'f&ortran_or01depe': (2, 2, {'descr': '|u2', 'fortrr':(False, 'ihape': (2, 2, !, }\x85o     \xdf\xdf\xe6 \x02\xff";
        let err = read_i64_from(&bytes[..], Path::new("a.npy"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("a.npy") && err.contains("nests brackets"),
            "{err}"
        );
    }

    #[test]
    fn oversized_and_structured_headers_are_refused() {
        let mut long = b"\x93NUMPY\x02\x00".to_vec();
        long.extend(u32::MAX.to_le_bytes());
        let err = read_f32_from(&long[..], Path::new("a.npy"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("header of 4294967295 bytes"), "{err}");
        let header = b"{'descr': [('x', '<f4')], 'fortran_order': False, 'shape': (1,), }";
        let mut structured = b"\x93NUMPY\x01\x00".to_vec();
        structured.extend((header.len() as u16).to_le_bytes());
        structured.extend(header);
        let err = read_f32_from(&structured[..], Path::new("a.npy"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("structured dtype"), "{err}");
    }
}
