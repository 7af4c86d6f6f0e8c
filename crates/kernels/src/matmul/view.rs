//! Strided matrix views into slices: the operands of the tile products.

/// A read-only strided matrix inside a slice: element `(r, c)` is `data[offset + r·rs + c·cs]`.
/// Strides may be zero (broadcast) and need not be row-major; transposing is free.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Mat<'a> {
    pub data: &'a [f32],
    pub offset: usize,
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
    pub cs: usize,
}

impl Mat<'_> {
    /// The transpose, as a view of the same elements.
    pub fn t(self) -> Self {
        Self { rows: self.cols, cols: self.rows, rs: self.cs, cs: self.rs, ..self }
    }

    /// Whether every element lies inside `data`.
    pub fn in_bounds(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || last_index(self.offset, self.rows, self.cols, self.rs, self.cs) < self.data.len()
    }
}

/// A mutable row-major matrix inside a slice: element `(r, c)` is `data[offset + r·rs + c]`, with
/// `rs ≥ cols` so distinct elements never alias.
#[derive(Debug)]
pub(crate) struct MatMut<'a> {
    pub data: &'a mut [f32],
    pub offset: usize,
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
}

impl MatMut<'_> {
    /// Whether every element lies inside `data`.
    pub fn in_bounds(&self) -> bool {
        self.rows == 0 || self.cols == 0 || last_index(self.offset, self.rows, self.cols, self.rs, 1) < self.data.len()
    }
}

fn last_index(offset: usize, rows: usize, cols: usize, rs: usize, cs: usize) -> usize {
    offset + (rows - 1) * rs + (cols - 1) * cs
}

/// The checks every tile product makes before touching memory: `a` `[m, k]`, `b` `[k, n]`, `dst`
/// `[m, n]` agree, every view lies inside its slice, and `dst`'s rows do not overlap.
///
/// # Panics
/// When one fails (an internal invariant of the kernels).
pub(crate) fn check_product(dst: &MatMut, a: &Mat, b: &Mat) {
    let (m, n, k) = (dst.rows, dst.cols, a.cols);
    assert!(
        a.rows == m && b.rows == k && b.cols == n,
        "matmul: [{m}, {n}] ← [{}, {k}] · [{}, {}]",
        a.rows,
        b.rows,
        b.cols
    );
    assert!(a.in_bounds() && b.in_bounds() && dst.in_bounds(), "matmul: a view out of bounds");
    assert!(dst.rs >= n, "matmul: destination rows overlap");
}
