//! y = K x for the symmetric KKT matrix stored as its upper triangle in CSC form (the
//! refinement's residual and the solves' check, `kkt.rs`), with the columns grouped.
//!
//! The plain product walks one column j at a time: y_i += K_ij x_j for the rows above
//! the diagonal, and one running sum (K x)_j = K_jj x_j + Σ_i K_ij x_i, a chain of
//! dependent additions.
//!
//! Consecutive columns often have the same rows above the first of them: a control
//! point's x, y and z columns, and the rows of one constraint. [`Symv::new`] groups up
//! to [`MAX_GROUP`] such columns once per pattern; the product then visits each shared
//! row once for the whole group, with one running sum per column. The chains of a group
//! run side by side, and each shared row index, x_i and y_i is read once per group
//! instead of once per column. On the plant's matrix as it was when this was measured
//! (337 rows, 3256 stored entries) the 337 columns formed 124 groups (17 of one column,
//! 37 of two, 34 of three, 36 of four) and 2589 entries lay in shared rows; its 345
//! columns and 3360 entries now form 128 groups (17, 41, 34 and 36). Measured in one binary with the method
//! switched, 15 alternating runs of the residual of a settled hold's matrix: 3.03 µs
//! (min; median 3.13) plain, 2.69 µs (median 2.78) grouped, 0.89×; a steady hold step
//! with the innervation QP executes 746k instead of 752k instructions (cachegrind).
//! Each group's column starts and which columns hold the triangle are planned too, so
//! the product reads neither column pointers nor the row indices inside a group: 2.78 →
//! 2.42 µs (min of 10 alternating runs, two binaries).
//!
//! With x cut to y's length once per group, one bounds test of each shared row serves
//! both x_i and y_i (2026-12-25): 33.4k → 31.5k instructions per product (callgrind,
//! the probe's hold), the same numbers.
//!
//! Measured and not kept (2026-12-25): no clearing of y, each y_j set by its own
//! column's sum (its first write, the groups being in column order) as 0.0 + sum, the
//! same bits. Callgrind counted 41.1k → 39.7k instructions per innervation step, but
//! all of that is the memset of y, which it counts by the byte (2.8k); the product
//! itself took 1.4k more, y's pointer reloaded from the stack in the shared-row loops
//! (also with the 0.0 added to the first term instead, the same value, and with x cut
//! once per product).
//!
//! Every sum is formed in the plain product's order, so the two agree bit for bit
//! (tested): a shared row's y_i still receives its columns' terms in column order, each
//! column's running sum still adds its rows in row order, and the rows a column has
//! inside its own group (the triangle of the group's diagonal block) follow, column by
//! column, as in the plain product.

// the fixed-width kernel indexes small arrays by position on purpose: the loops are
// over const bounds and unroll
#![allow(clippy::needless_range_loop)]

use super::supernodal::narrow;

/// Most columns one group holds.
pub(crate) const MAX_GROUP: usize = 4;

/// A run of `width` columns from `first` whose rows above `first` are the same
/// `shared` rows (each column's first `shared` entries, from `start`). Column c then has
/// either every row first..first + c (bit c of `dense` set) or none of them, and its
/// diagonal last.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Group {
    first: u32,
    width: u8,
    dense: u8,
    shared: u32,
    start: [u32; MAX_GROUP],
}

/// The column groups of one upper-CSC pattern, planned once.
#[derive(Clone, Debug)]
pub(crate) struct Symv {
    groups: Vec<Group>,
}

impl Symv {
    /// Groups the columns of the upper CSC pattern (`col_ptr`, `row_idx`; rows sorted
    /// within each column, the diagonal its last entry): greedily from the left, a
    /// column joins the group before it while the group has fewer than [`MAX_GROUP`]
    /// columns, the column has exactly the first column's rows above that column, and
    /// inside the group it has either every earlier column's row (a dense diagonal
    /// block: a control point's x, y and z) or none (the rows of one constraint). The
    /// last condition keeps a column that shares few rows with a group out of it, so
    /// that it can start its own (any grouping would give the same product).
    pub(crate) fn new(col_ptr: &[usize], row_idx: &[usize]) -> Self {
        let n = col_ptr.len() - 1;
        let above = |col: usize, first: usize| -> &[usize] {
            let rows = &row_idx[col_ptr[col]..col_ptr[col + 1]];
            &rows[..rows.partition_point(|&i| i < first)]
        };
        let mut groups = Vec::new();
        let mut j = 0;
        while j < n {
            let base = above(j, j);
            let mut width = 1;
            while width < MAX_GROUP && j + width < n && {
                let col = j + width;
                let rows = &row_idx[col_ptr[col]..col_ptr[col + 1] - 1];
                let inside = &rows[base.len().min(rows.len())..];
                above(col, j) == base && (inside.is_empty() || inside.iter().copied().eq(j..col))
            } {
                width += 1;
            }
            let dense = (1..width)
                .filter(|&c| col_ptr[j + c + 1] - col_ptr[j + c] > base.len() + 1)
                .fold(0u8, |m, c| m | 1 << c);
            let mut start = [0u32; MAX_GROUP];
            for (c, st) in start.iter_mut().enumerate().take(width) {
                *st = narrow::<u32>(col_ptr[j + c]);
            }
            groups.push(Group {
                first: narrow(j),
                width: width as u8,
                dense,
                shared: narrow(base.len()),
                start,
            });
            j += width;
        }
        Symv { groups }
    }

    /// Number of groups (tests and diagnostics).
    #[cfg(test)]
    pub(crate) fn n_groups(&self) -> usize {
        self.groups.len()
    }

    /// y = K x for the values `val` (upper-CSC order) of the pattern this was planned for
    /// (`row_idx` its row indices).
    pub(crate) fn apply(&self, row_idx: &[usize], val: &[f64], x: &[f64], y: &mut [f64]) {
        y.fill(0.0);
        for g in &self.groups {
            match g.width {
                1 => group::<1>(g, row_idx, val, x, y),
                2 => group::<2>(g, row_idx, val, x, y),
                3 => group::<3>(g, row_idx, val, x, y),
                _ => group::<4>(g, row_idx, val, x, y),
            }
        }
    }
}

/// The product's terms of the `W` columns of group `g`.
fn group<const W: usize>(g: &Group, row_idx: &[usize], val: &[f64], x: &[f64], y: &mut [f64]) {
    let (j, shared) = (g.first as usize, g.shared as usize);
    // x cut to y's length, so that one bounds test of a shared row serves x_i and y_i
    let x = &x[..y.len()];
    let start: [usize; W] = std::array::from_fn(|c| g.start[c] as usize);
    // the rows inside the group each column has (none, or all c before it)
    let inside: [usize; W] = std::array::from_fn(|c| if g.dense & 1 << c != 0 { c } else { 0 });
    let xs: [f64; W] = std::array::from_fn(|c| x[j + c]);
    let mut acc: [f64; W] = std::array::from_fn(|c| val[start[c] + shared + inside[c]] * xs[c]);
    let rows = &row_idx[start[0]..start[0] + shared];
    // (each column's slice has the rows' length, so the indexing below needs no checks)
    let cols: [&[f64]; W] = std::array::from_fn(|c| &val[start[c]..][..rows.len()]);
    for r in 0..rows.len() {
        let i = rows[r];
        let xi = x[i];
        let mut yi = y[i];
        for c in 0..W {
            let a = cols[c][r];
            yi += a * xs[c];
            acc[c] += a * xi;
        }
        y[i] = yi;
    }
    // each column's rows inside the group (rows j, j + 1, …: its diagonal block's
    // triangle), then its sum
    for c in 0..W {
        let tri = &val[start[c] + shared..][..inside[c]];
        for (r, &a) in tri.iter().enumerate() {
            y[j + r] += a * xs[c];
            acc[c] += a * x[j + r];
        }
        y[j + c] += acc[c];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain product, one column at a time: the reference the groups must match.
    fn plain(col_ptr: &[usize], row_idx: &[usize], val: &[f64], x: &[f64], y: &mut [f64]) {
        y.fill(0.0);
        for (j, &xj) in x.iter().enumerate() {
            let (lo, diag) = (col_ptr[j], col_ptr[j + 1] - 1);
            let mut yj = val[diag] * xj;
            for (&i, &a) in row_idx[lo..diag].iter().zip(&val[lo..diag]) {
                y[i] += a * xj;
                yj += a * x[i];
            }
            y[j] += yj;
        }
    }

    /// A random upper pattern of `nodes` nodes of 1 to 4 columns each (dense diagonal
    /// blocks, dense node-to-node blocks, as a control point's), with some single
    /// entries sprinkled in so that not every node's columns share their rows.
    fn pattern(nodes: usize, seed: u64) -> (Vec<usize>, Vec<usize>) {
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 33) as usize
        };
        let widths: Vec<usize> = (0..nodes).map(|_| 1 + next() % 4).collect();
        let starts: Vec<usize> = widths
            .iter()
            .scan(0, |acc, w| {
                let s = *acc;
                *acc += w;
                Some(s)
            })
            .collect();
        let n: usize = widths.iter().sum();
        let mut cols: Vec<Vec<usize>> = vec![Vec::new(); n];
        for b in 0..nodes {
            for a in 0..b {
                if next() % 3 == 0 {
                    for c in starts[b]..starts[b] + widths[b] {
                        cols[c].extend(starts[a]..starts[a] + widths[a]);
                    }
                }
            }
            for c in starts[b]..starts[b] + widths[b] {
                cols[c].extend(starts[b]..=c);
            }
        }
        for _ in 0..n / 3 {
            let (i, j) = (next() % n, next() % n);
            let (i, j) = (i.min(j), i.max(j));
            cols[j].push(i);
        }
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        for mut c in cols {
            c.sort_unstable();
            c.dedup();
            row_idx.extend(c);
            col_ptr.push(row_idx.len());
        }
        (col_ptr, row_idx)
    }

    /// The grouped product is the plain one bit for bit, on patterns that group and on
    /// values of mixed sign and magnitude (where another order of the sums would show).
    #[test]
    fn grouped_product_is_the_plain_one_bit_for_bit() {
        for seed in 1..=20 {
            let (col_ptr, row_idx) = pattern(40, seed);
            let n = col_ptr.len() - 1;
            let nnz = row_idx.len();
            let val: Vec<f64> = (0..nnz)
                .map(|k| ((k * 7919 + seed as usize) % 1013) as f64 / 97.0 - 5.0)
                .map(|v| v * 10f64.powi((v * 3.0) as i32 % 7))
                .collect();
            let x: Vec<f64> = (0..n).map(|i| ((i * 31) % 17) as f64 / 3.0 - 2.5).collect();
            let plan = Symv::new(&col_ptr, &row_idx);
            assert!(plan.n_groups() < n, "seed {seed}: some columns group");
            let covered: usize = plan.groups.iter().map(|g| g.width as usize).sum();
            assert_eq!(covered, n, "seed {seed}: every column once");
            let (mut y_plain, mut y) = (vec![f64::NAN; n], vec![f64::NAN; n]);
            plain(&col_ptr, &row_idx, &val, &x, &mut y_plain);
            plan.apply(&row_idx, &val, &x, &mut y);
            for i in 0..n {
                assert_eq!(y[i].to_bits(), y_plain[i].to_bits(), "seed {seed} row {i}");
            }
        }
    }

    /// A group holds only columns with the first one's rows above it, at most
    /// [`MAX_GROUP`] of them, and a column with other rows starts a new group.
    #[test]
    fn groups_share_the_rows_above_their_first_column() {
        // columns 0..3: a 3×3 dense diagonal block (one node); column 3 has rows 0 and
        // 3, column 4 rows 0, 3 and 4 (shares {0} above 3), column 5 rows 1 and 5 (not)
        let cols: [&[usize]; 6] = [&[0], &[0, 1], &[0, 1, 2], &[0, 3], &[0, 3, 4], &[1, 5]];
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        for c in cols {
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        let plan = Symv::new(&col_ptr, &row_idx);
        let got: Vec<(u32, u8, u32)> = plan
            .groups
            .iter()
            .map(|g| (g.first, g.width, g.shared))
            .collect();
        assert_eq!(got, vec![(0, 3, 0), (3, 2, 1), (5, 1, 1)]);
        // a run of identical columns longer than MAX_GROUP is cut
        let n = 2 * MAX_GROUP + 1;
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        for j in 0..n {
            row_idx.extend(0..=j);
            col_ptr.push(row_idx.len());
        }
        let plan = Symv::new(&col_ptr, &row_idx);
        let widths: Vec<u8> = plan.groups.iter().map(|g| g.width).collect();
        assert_eq!(widths, vec![MAX_GROUP as u8, MAX_GROUP as u8, 1]);
    }
}
