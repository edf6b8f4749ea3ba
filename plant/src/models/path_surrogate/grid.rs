//! Evaluating a grid: the tensor product of 4-point cubic Lagrange stencils over its
//! interleaved samples, and the linear continuation of the lengths outside it.

use nalgebra::{DMatrix, DVector};

use super::{Grid, Target};

/// The four cubic Lagrange weights of the points at -1, 0, 1, 2 at position t.
#[inline]
fn weights(t: f64) -> [f64; 4] {
    let (a, b, c, d) = (t + 1.0, t, t - 1.0, t - 2.0);
    [
        -b * c * d / 6.0,
        a * c * d / 2.0,
        -a * b * d / 2.0,
        a * b * c / 6.0,
    ]
}

/// values[f] += Σ_i w[i] row[i nf + f] over the 4 nodes of a stencil row (nf = values.len()).
#[inline]
fn accumulate_row(values: &mut [f64], row: &[f32], w: &[f64; 4]) {
    let nf = values.len();
    let (c0, rest) = row.split_at(nf);
    let (c1, rest) = rest.split_at(nf);
    let (c2, c3) = rest.split_at(nf);
    let nodes = c0.iter().zip(c1).zip(c2.iter().zip(&c3[..nf]));
    for (v, ((&s0, &s1), (&s2, &s3))) in values.iter_mut().zip(nodes) {
        *v += w[0] * f64::from(s0)
            + w[1] * f64::from(s1)
            + w[2] * f64::from(s2)
            + w[3] * f64::from(s3);
    }
}

impl Grid {
    /// The grid's points along grid coordinate `k`.
    pub(super) fn point(&self, k: usize, i: usize) -> f64 {
        self.lo[k] + self.step[k] * i as f64
    }

    /// Along grid coordinate `k` at x: x clamped into the grid, its position there in steps
    /// from the first point, and the first point of its stencil (the cell's left neighbour,
    /// shifted inward at the edges).
    pub(super) fn locate(&self, k: usize, x: f64) -> (f64, f64, usize) {
        let hi = self.point(k, self.points[k] - 1);
        let xc = x.clamp(self.lo[k], hi);
        let u = (xc - self.lo[k]) / self.step[k];
        // u >= 0 (x is clamped into the grid), so truncation is its floor.
        let cell = u.max(0.0) as usize;
        let first = cell.saturating_sub(1).min(self.points[k] - 4);
        (xc, u, first)
    }

    /// Adds this grid's functions at `q` to `lengths` and `arms`.
    pub(super) fn evaluate(&self, q: &[f64], lengths: &mut DVector<f64>, arms: &mut DMatrix<f64>) {
        let d = self.coordinates.len();
        let nf = self.targets.len();
        // Per coordinate: the stencil's first sample, the weights, the clamped offset.
        let mut base = 0usize;
        let mut w = [[0.0; 4]; 8];
        let mut offset = [0.0; 8];
        assert!(d <= 8, "at most 8 coordinates per grid");
        for k in 0..d {
            let x = q[self.coordinates[k]];
            let (xc, u, first) = self.locate(k, x);
            offset[k] = x - xc;
            w[k] = weights(u - first as f64 - 1.0);
            base += first * self.strides[k];
        }
        // Zeroed storage for the nf sums: a small array for the usual few muscles per grid.
        let (mut small, mut large, mut heap);
        let values: &mut [f64] = if nf <= 16 {
            small = [0.0f64; 16];
            &mut small[..nf]
        } else if nf <= 64 {
            large = [0.0f64; 64];
            &mut large[..nf]
        } else {
            heap = vec![0.0; nf];
            &mut heap
        };
        // Every corner of the 4^d stencil, as 4^(d-1) rows of 4 nodes along the first grid
        // coordinate, whose samples are contiguous (its stride is one node).
        let w0 = w[0];
        let rows = if d == 0 {
            // No coordinates: the one node.
            for (v, &c) in values.iter_mut().zip(&self.values[..nf]) {
                *v += f64::from(c);
            }
            0
        } else {
            1usize << (2 * (d - 1))
        };
        for row in 0..rows {
            let mut node = base;
            let mut weight = 1.0;
            for (k, (wk, stride)) in w[1..d].iter().zip(&self.strides[1..]).enumerate() {
                let i = (row >> (2 * k)) & 3;
                node += i * stride;
                weight *= wk[i];
            }
            let c = &self.values[node * nf..(node + 4) * nf];
            let w = [
                w0[0] * weight,
                w0[1] * weight,
                w0[2] * weight,
                w0[3] * weight,
            ];
            accumulate_row(values, c, &w);
        }
        // The weights sum to 1, so the bases add unweighted.
        for (v, b) in values.iter_mut().zip(&self.base) {
            *v += b;
        }
        let rows = arms.nrows();
        let arms = arms.as_mut_slice();
        for (target, &v) in self.targets.iter().zip(values.iter()) {
            if let Target::MomentArm { muscle, coordinate } = *target {
                arms[muscle * rows + coordinate] = v;
            }
        }
        for (f, rows) in &self.lengths {
            let Target::Length { muscle } = self.targets[*f] else {
                unreachable!("a grid's length entries point at lengths")
            };
            let mut l = values[*f];
            for (k, &r) in rows.iter().enumerate() {
                l -= values[r] * offset[k];
            }
            lengths[muscle] = l;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stencil_reproduces_cubics() {
        let f = |x: f64| 0.3 - 1.2 * x + 0.7 * x * x - 0.25 * x * x * x;
        for t in [-1.0, -0.3, 0.0, 0.37, 1.0, 1.5, 2.0] {
            let w = weights(t);
            let s: f64 = (0..4).map(|i| w[i] * f(i as f64 - 1.0)).sum();
            assert!((s - f(t)).abs() < 1e-12, "t {t}: {s} vs {}", f(t));
        }
    }
}
