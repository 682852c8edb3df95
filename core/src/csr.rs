//! Compressed sparse rows: one list of ids per superpoint, stored as offsets + ids.

/// Lists of ids, row `i` being `id[offset[i]..offset[i + 1]]`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Csr {
    /// `rows + 1` monotone offsets into `id`, starting at 0 and ending at `id.len()`.
    pub offset: Vec<u32>,
    /// The concatenated rows.
    pub id: Vec<u32>,
}

impl Csr {
    /// Builds from one list per row, keeping each list's order.
    pub fn from_rows<R: AsRef<[u32]>>(rows: &[R]) -> Self {
        let mut offset = Vec::with_capacity(rows.len() + 1);
        let mut id = Vec::new();
        offset.push(0);
        for row in rows {
            id.extend_from_slice(row.as_ref());
            offset.push(id.len() as u32);
        }
        Csr { offset, id }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.offset.len().saturating_sub(1)
    }

    /// Row `i`. Panics when `i` is out of range (validated CSRs only).
    pub fn row(&self, i: usize) -> &[u32] {
        &self.id[self.offset[i] as usize..self.offset[i + 1] as usize]
    }

    /// Iterates over the rows in order.
    pub fn iter(&self) -> impl Iterator<Item = &[u32]> + '_ {
        (0..self.rows()).map(move |i| self.row(i))
    }

    /// Checks the structure against `columns` (ids must be below it); returns the problem.
    pub fn check(&self, columns: usize) -> Result<(), String> {
        if self.offset.first() != Some(&0) {
            return Err("offsets must start at 0".into());
        }
        if let Some(i) = self.offset.windows(2).position(|w| w[1] < w[0]) {
            return Err(format!("offsets decrease at row {i}"));
        }
        let last = *self.offset.last().unwrap_or(&0) as usize;
        if last != self.id.len() {
            return Err(format!("last offset {last} != {} ids", self.id.len()));
        }
        if let Some(p) = self.id.iter().position(|&j| j as usize >= columns) {
            return Err(format!(
                "id {} at position {p} is out of range 0..{columns}",
                self.id[p]
            ));
        }
        Ok(())
    }
}
