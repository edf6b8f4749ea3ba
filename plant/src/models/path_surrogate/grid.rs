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
#[inline(always)]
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

/// One evaluation's 4^d stencil over a grid's interleaved samples.
struct Stencil<'a> {
    samples: &'a [f32],
    /// Nodes between neighbours along each grid coordinate (the first is 1).
    strides: &'a [usize],
    /// The four cubic weights along each grid coordinate.
    weights: &'a [[f64; 4]],
    /// The stencil's first node.
    base: usize,
}

impl Stencil<'_> {
    /// values[f] += the stencil's weighted sum of function f. On x86-64 CPUs with AVX2 the same
    /// loop is run compiled for it (four lanes where SSE2 has two; the same operations in the
    /// same order, so the same bits).
    fn accumulate(&self, values: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.accumulate_avx2(values) };
        }
        self.accumulate_rows(values)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn accumulate_avx2(&self, values: &mut [f64]) {
        self.accumulate_rows(values)
    }

    /// Every corner of the stencil, as 4^(d-1) rows of 4 nodes along the first grid coordinate,
    /// whose samples are contiguous (its stride is one node).
    #[inline(always)]
    fn accumulate_rows(&self, values: &mut [f64]) {
        let nf = values.len();
        let (w0, others) = self
            .weights
            .split_first()
            .expect("a stencil has a coordinate");
        let rows = 1usize << (2 * others.len());
        for row in 0..rows {
            let mut node = self.base;
            let mut weight = 1.0;
            for (k, (wk, stride)) in others.iter().zip(&self.strides[1..]).enumerate() {
                let i = (row >> (2 * k)) & 3;
                node += i * stride;
                weight *= wk[i];
            }
            let c = &self.samples[node * nf..(node + 4) * nf];
            let w = [
                w0[0] * weight,
                w0[1] * weight,
                w0[2] * weight,
                w0[3] * weight,
            ];
            accumulate_row(values, c, &w);
        }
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

    /// Adds this grid's functions at `q` to `lengths` and `arms` (a muscle's parts in
    /// several grids add up).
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
        // Zeroed storage for the nf sums: on the stack for the usual grids.
        let (mut small, mut large, mut heap);
        let values: &mut [f64] = if nf <= 16 {
            small = [0.0f64; 16];
            &mut small[..nf]
        } else if nf <= 256 {
            large = [0.0f64; 256];
            &mut large[..nf]
        } else {
            heap = vec![0.0; nf];
            &mut heap
        };
        if d == 0 {
            // No coordinates: the one node.
            for (v, &c) in values.iter_mut().zip(&self.values[..nf]) {
                *v += f64::from(c);
            }
        } else {
            let stencil = Stencil {
                samples: &self.values,
                strides: &self.strides[..d],
                weights: &w[..d],
                base,
            };
            stencil.accumulate(values);
        }
        // The weights sum to 1, so the bases add unweighted.
        for (v, b) in values.iter_mut().zip(&self.base) {
            *v += b;
        }
        let rows = arms.nrows();
        let arms = arms.as_mut_slice();
        for (target, &v) in self.targets.iter().zip(values.iter()) {
            match *target {
                Target::MomentArm { muscle, coordinate } => arms[muscle * rows + coordinate] += v,
                Target::Length { muscle } => lengths[muscle] += v,
            }
        }
        // Outside the grid: the lengths continue linearly with the edge moment arms.
        if offset[..d].iter().any(|&o| o != 0.0) {
            for (f, arm_rows) in &self.lengths {
                let Target::Length { muscle } = self.targets[*f] else {
                    unreachable!("a grid's length entries point at lengths")
                };
                for (k, &r) in arm_rows.iter().enumerate() {
                    lengths[muscle] -= values[r] * offset[k];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 build of the stencil loop gives the plain one's bits (where the CPU has AVX2).
    #[test]
    fn the_dispatched_stencil_matches_the_plain_loop_bit_for_bit() {
        let mut random = crate::integration::test_numbers(7);
        let (nf, points) = (37, [6usize, 5, 7]);
        let nodes: usize = points.iter().product();
        let samples: Vec<f32> = (0..nodes * nf).map(|_| random() as f32).collect();
        let strides = [1, points[0], points[0] * points[1]];
        for t in [0.13, 0.5, 0.97] {
            let weights: Vec<[f64; 4]> =
                (0..3).map(|k| super::weights(t - 0.2 * k as f64)).collect();
            for d in 1..=3 {
                let stencil = Stencil {
                    samples: &samples,
                    strides: &strides[..d],
                    weights: &weights[..d],
                    base: 1 + strides[d - 1],
                };
                let (mut plain, mut dispatched) = (vec![0.0; nf], vec![0.0; nf]);
                stencil.accumulate_rows(&mut plain);
                stencil.accumulate(&mut dispatched);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&plain), bits(&dispatched), "d = {d}, t = {t}");
            }
        }
    }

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
