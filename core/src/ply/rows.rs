//! Row sources: binary bodies with precomputed offsets, ASCII bodies split on whitespace.

use super::*;

/// A stream of element rows, value by value.
pub(super) trait Rows {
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

pub(super) struct BinaryRows<'a> {
    pub(super) body: &'a [u8],
    pub(super) pos: usize,
    pub(super) big_endian: bool,
    pub(super) origin: &'a Path,
}

impl BinaryRows<'_> {
    pub(super) fn truncated(&self, el: &Element, row: usize) -> Error {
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

pub(super) struct AsciiRows<'a> {
    pub(super) body: &'a [u8],
    /// Byte position of the next unread line.
    pub(super) pos: usize,
    /// 1-based number of the current line in the file.
    pub(super) line: usize,
    /// Tokens of the current line.
    pub(super) tokens: std::str::SplitAsciiWhitespace<'a>,
    pub(super) origin: &'a Path,
}

impl<'a> AsciiRows<'a> {
    pub(super) fn new(body: &'a [u8], header_lines: usize, origin: &'a Path) -> Self {
        AsciiRows {
            body,
            pos: 0,
            line: header_lines,
            tokens: "".split_ascii_whitespace(),
            origin,
        }
    }

    /// The next non-blank line, or `None` at the end of the body.
    pub(super) fn next_line(&mut self) -> Result<Option<&'a str>> {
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
