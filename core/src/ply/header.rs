//! The header: format, elements, properties and their scalar types.

use super::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Format {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Scalar {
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
    pub(super) fn parse(name: &str) -> Option<Scalar> {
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

    pub(super) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    pub(super) fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }

    pub(super) fn name(self) -> &'static str {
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
    pub(super) fn range(self) -> (i64, i64) {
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
    pub(super) fn decode(self, b: &[u8], big_endian: bool) -> f64 {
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
    pub(super) fn decode_int(self, b: &[u8], big_endian: bool) -> Option<i64> {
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
    pub(super) fn parse_token(self, tok: &str) -> Option<f64> {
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
pub(super) enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
pub(super) struct Property {
    pub(super) name: String,
    pub(super) kind: PropKind,
}

#[derive(Debug, Clone)]
pub(super) struct Element {
    pub(super) name: String,
    pub(super) count: usize,
    pub(super) props: Vec<Property>,
}

impl Element {
    /// Row size in bytes when every property is a scalar.
    pub(super) fn fixed_stride(&self) -> Option<usize> {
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
pub(super) struct Header {
    pub(super) format: Format,
    pub(super) elements: Vec<Element>,
    /// Number of header lines (the body's first line is `lines + 1`).
    pub(super) lines: usize,
}

impl Header {
    pub(super) fn parse(reader: &mut impl BufRead, origin: &Path) -> Result<Header> {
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
                    parse_property(element, &words, text, &|m| err(line_no, m))?;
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

/// One `property` line of `element`: `words` after the keyword, `text` the whole line; `err`
/// names the line.
fn parse_property(
    element: &mut Element,
    words: &[&str],
    text: &str,
    err: &dyn Fn(String) -> Error,
) -> Result<()> {
    let ty = |t: &str, prop: &str| {
        Scalar::parse(t).ok_or_else(|| {
            err(format!(
                "unknown property type {t:?} for property {prop} of element {}",
                element.name
            ))
        })
    };
    let (name, kind) = match words {
        ["list", count, item, name] => (
            *name,
            PropKind::List {
                count: ty(count, name)?,
                item: ty(item, name)?,
            },
        ),
        [t, name] if *t != "list" => (*name, PropKind::Scalar(ty(t, name)?)),
        _ => {
            return Err(err(format!(
                "expected \"property <type> <name>\" or \"property list \
                     <count type> <item type> <name>\", found {text:?}"
            )));
        }
    };
    if let PropKind::List { count, .. } = kind
        && count.is_float()
    {
        return Err(err(format!(
            "list property {name} of element {}: count type {} is not an \
                 integer type",
            element.name,
            count.name()
        )));
    }
    if element.props.iter().any(|p| p.name == name) {
        return Err(err(format!(
            "property {name} of element {} declared twice",
            element.name
        )));
    }
    element.props.push(Property {
        name: name.to_string(),
        kind,
    });
    Ok(())
}

/// `v` as an integer, when it is one (and exactly representable).
pub(super) fn float_to_int(v: f64) -> Option<i64> {
    (v.fract() == 0.0 && v.abs() <= 9.0e15).then_some(v as i64)
}

pub(super) fn shorten(s: &str) -> String {
    s.chars().take(40).collect()
}
