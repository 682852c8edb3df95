//! Union-find over `0..n` with the lower index as the root of a union (so a set's root is its
//! smallest member once every union is done) and path halving: DBSCAN's core-point forest
//! and the scan simulator's mesh components.

/// Disjoint sets of `0..n`.
pub(crate) struct Forest(Vec<u32>);

impl Forest {
    /// `n` singletons.
    pub(crate) fn new(n: usize) -> Self {
        Forest((0..n as u32).collect())
    }

    /// The root of `x`'s set.
    #[inline]
    pub(crate) fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let parent = self.0[x as usize];
            self.0[x as usize] = self.0[parent as usize];
            x = parent;
        }
        x
    }

    /// Joins the sets of `a` and `b` under the lower root.
    #[inline]
    pub(crate) fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.0[hi as usize] = lo;
        }
    }
}
