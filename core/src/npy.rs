//! NumPy `.npy` arrays (through `npyz`), widened to the types the importers need.

use std::io::{BufReader, Read};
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

/// An opened `.npy` stream with its element type code, element size and shape.
type OpenNpy<R> = (NpyFile<R>, TypeChar, u64, Vec<usize>);

fn open<R: Read>(reader: R, path: &Path) -> Result<OpenNpy<R>> {
    let npy = NpyFile::new(reader)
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
}
