//! Iso-lines of a function sampled on a rectilinear grid (marching squares with linear
//! interpolation along cell edges). No crate in the stack contours, so this is ours.
//!
//! Saddle cells (two opposite corners above the level) are split by the cell-centre
//! average, the usual disambiguation. Cells with a non-finite corner (a failed grid
//! point) are skipped, so a contour stops there instead of inventing values.

/// A segment of an iso-line: two points (x, y).
pub type Segment = [(f64, f64); 2];

/// Iso-line segments of `z` at `level`; `z[j][i]` is the value at (`x[i]`, `y[j]`).
/// Rows of the wrong length give no segments for their cells.
pub fn contour(x: &[f64], y: &[f64], z: &[Vec<f64>], level: f64) -> Vec<Segment> {
    let mut out = Vec::new();
    if x.len() < 2 || y.len() < 2 || z.len() != y.len() {
        return out;
    }
    for j in 0..y.len() - 1 {
        if z[j].len() != x.len() || z[j + 1].len() != x.len() {
            continue;
        }
        for i in 0..x.len() - 1 {
            // corners counter-clockwise from (i, j)
            let p = [
                (x[i], y[j], z[j][i]),
                (x[i + 1], y[j], z[j][i + 1]),
                (x[i + 1], y[j + 1], z[j + 1][i + 1]),
                (x[i], y[j + 1], z[j + 1][i]),
            ];
            if p.iter().any(|c| !c.2.is_finite()) {
                continue;
            }
            let above: Vec<bool> = p.iter().map(|c| c.2 >= level).collect();
            // crossing point on edge k (corner k to corner k+1)
            let cross = |k: usize| {
                // interpolate from the lower corner, so that the two cells sharing an
                // edge compute bit-identical crossing points (closed contours)
                let (a, b) = (p[k], p[(k + 1) % 4]);
                let (a, b) = if (a.0, a.1) <= (b.0, b.1) {
                    (a, b)
                } else {
                    (b, a)
                };
                let t = (level - a.2) / (b.2 - a.2);
                (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
            };
            let edges: Vec<usize> = (0..4).filter(|&k| above[k] != above[(k + 1) % 4]).collect();
            match edges.len() {
                2 => out.push([cross(edges[0]), cross(edges[1])]),
                4 => {
                    let centre = p.iter().map(|c| c.2).sum::<f64>() / 4.0;
                    // pair each crossing with the one that keeps the centre's side connected
                    if (centre >= level) == above[0] {
                        out.push([cross(0), cross(1)]);
                        out.push([cross(2), cross(3)]);
                    } else {
                        out.push([cross(3), cross(0)]);
                        out.push([cross(1), cross(2)]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// `n` evenly spaced levels strictly inside the finite range of `z` (none if flat).
pub fn levels(z: &[Vec<f64>], n: usize) -> Vec<f64> {
    let vals = z.iter().flatten().copied().filter(|v| v.is_finite());
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return Vec::new();
    }
    (1..=n)
        .map(|k| lo + (hi - lo) * k as f64 / (n + 1) as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| -1.0 + 2.0 * i as f64 / (n - 1) as f64)
            .collect()
    }

    #[test]
    fn plane_gives_a_straight_line() {
        let (x, y) = (grid(11), grid(7));
        let z: Vec<Vec<f64>> = y.iter().map(|_| x.to_vec()).collect();
        let segs = contour(&x, &y, &z, 0.33);
        // one segment per cell row, all at x = 0.33
        assert_eq!(segs.len(), y.len() - 1);
        for s in &segs {
            for p in s {
                assert!((p.0 - 0.33).abs() < 1e-12, "{p:?}");
            }
        }
    }

    #[test]
    fn paraboloid_gives_a_closed_circle() {
        let (x, y) = (grid(41), grid(41));
        let z: Vec<Vec<f64>> = y
            .iter()
            .map(|&y| x.iter().map(|&x| x * x + y * y).collect())
            .collect();
        // a level no grid value equals (a contour through a grid vertex is degenerate)
        let level: f64 = 0.2601;
        let segs = contour(&x, &y, &z, level);
        assert!(segs.len() > 40);
        // every end point lies near the circle (linear interpolation error)
        for s in &segs {
            for p in s {
                assert!(
                    ((p.0 * p.0 + p.1 * p.1).sqrt() - level.sqrt()).abs() < 0.005,
                    "{p:?}"
                );
            }
        }
        // closed: every end point is shared by exactly two segments
        let key = |p: &(f64, f64)| ((p.0 * 1e9).round() as i64, (p.1 * 1e9).round() as i64);
        let mut count = std::collections::HashMap::new();
        for s in &segs {
            for p in s {
                *count.entry(key(p)).or_insert(0) += 1;
            }
        }
        assert!(count.values().all(|&c| c == 2));
    }

    #[test]
    fn nan_cells_are_skipped_and_levels_span_the_range() {
        let (x, y) = (grid(3), grid(3));
        let mut z: Vec<Vec<f64>> = y.iter().map(|_| x.to_vec()).collect();
        z[0][0] = f64::NAN;
        let segs = contour(&x, &y, &z, 0.5);
        // the cells touching (0, 0) do not contain x = 0.5; the right column does
        assert_eq!(segs.len(), 2);
        let l = levels(&z, 3);
        assert_eq!(l, vec![-0.5, 0.0, 0.5]);
        assert!(levels(&[vec![1.0, 1.0]], 3).is_empty());
    }
}
