//! Prototypes of faster tick kernels, measured against the core's on the Cortex-M4F by the
//! `adaptrack-probes` binary (see README.md, "Where the instructions go"). They are proposals for
//! `core/src`, not used by the controller: the host tests below check that each computes what the
//! core computes (to rounding, where the order of a sum changes).
//!
//! - [`step_upper`]: the Algorithm 2 critic step (difference-of-bases regressor) on the upper
//!   triangle only, in two fused passes, with no temporary matrices: the core builds `z z^T`,
//!   `z' z'^T`, `P`, `diag P`, `2 P - diag P`, `H o P` and the update as separate D x D matrices.
//! - [`greedy_gain_one`]: the greedy gain for one control, `G = -H_cs / H_cc`, without the general
//!   LDL^T solve.
//! - [`all_within`] alone instead of `all_finite & all_within`: `|x| <= limit` is already false for
//!   NaN and for infinities when the limit is finite (the configuration requires it).
//! - [`select_each`]: a per-entry select instead of `pick` on whole matrices, which the compiler
//!   turns into a branch around a copy (the copy is what makes the learning-skipped ticks dearer).

use nalgebra::{SMatrix, SVector};

/// The Algorithm 2 step with the difference-of-bases regressor, `P = z z^T - gamma z' z'^T`, on the
/// upper triangle: returns the candidate matrix (both triangles written) and the TD error, as
/// `QuadraticCritic::step` does for `Algorithm::Modified` with `Regressor::DifferenceOfBases`.
pub fn step_upper<const D: usize>(
    h: &SMatrix<f32, D, D>,
    rate: f32,
    normalized: bool,
    discount: f32,
    z: &SVector<f32, D>,
    z_next: &SVector<f32, D>,
    cost: f32,
) -> (SMatrix<f32, D, D>, f32) {
    let z = &z.data.0[0];
    let zn = &z_next.data.0[0];
    let cols = &h.data.0;
    // Pass 1: sum_{i<=j} w_ij H_ij P_ij and |phi|^2 = sum_{i<=j} (w_ij P_ij)^2, w = 1 on the
    // diagonal and 2 off it (column-major storage: column j holds rows 0..=j of the upper triangle).
    let mut weighted = 0.0f32;
    let mut norm2 = 0.0f32;
    for (j, (col, (zj, znj))) in cols.iter().zip(z.iter().zip(zn)).enumerate() {
        for (i, (hij, (zi, zni))) in col.iter().zip(z.iter().zip(zn)).enumerate().take(j + 1) {
            let p = zi * zj - zni * znj * discount;
            let phi = if i == j { p } else { p + p };
            weighted += hij * phi;
            norm2 += phi * phi;
        }
    }
    let td = 0.5 * weighted - cost;
    let mut eta = rate;
    if normalized {
        eta /= 1.0 + norm2;
    }
    let step = eta * td;
    // Pass 2: the update of the upper triangle, mirrored.
    let mut out = *h;
    for j in 0..D {
        for i in 0..=j {
            let (zi, zj) = (z.get(i).copied().unwrap_or(0.0), z.get(j).copied().unwrap_or(0.0));
            let (zni, znj) = (zn.get(i).copied().unwrap_or(0.0), zn.get(j).copied().unwrap_or(0.0));
            let p = zi * zj - zni * znj * discount;
            let phi = if i == j { p } else { p + p };
            let v = h.get((i, j)).copied().unwrap_or(0.0) - phi * step;
            if let Some(slot) = out.get_mut((i, j)) {
                *slot = v;
            }
            if let Some(slot) = out.get_mut((j, i)) {
                *slot = v;
            }
        }
    }
    (out, td)
}

/// The greedy gain for one control (M = 1), `G = -H_cs / H_cc`, and whether `H_cc > guard`; when
/// the guard fails the divisor is 1 (finite, meaningless), as in the core's `guarded_solve`.
pub fn greedy_gain_one<const S: usize, const D: usize>(
    h: &SMatrix<f32, D, D>,
    guard: f32,
) -> (SMatrix<f32, 1, S>, bool) {
    let cc = h.get((S, S)).copied().unwrap_or(0.0);
    let ok = cc > guard;
    let d = if ok { cc } else { 1.0 };
    (SMatrix::<f32, 1, S>::from_fn(|_, j| -(h.get((S, j)).copied().unwrap_or(0.0) / d)), ok)
}

/// True if every entry is finite (the core's `all_finite`).
#[inline]
pub fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f32, R, C>) -> bool {
    m.iter().fold(true, |ok, x| ok & x.is_finite())
}

/// True if every entry has magnitude at most `limit` (the core's `all_within`; false for NaN, and
/// for infinities when `limit` is finite).
#[inline]
pub fn all_within<const R: usize, const C: usize>(m: &SMatrix<f32, R, C>, limit: f32) -> bool {
    m.iter().fold(true, |ok, x| ok & (x.abs() <= limit))
}

/// The core's `pick` on a whole value.
#[inline(always)]
pub fn pick<T: Copy>(cond: bool, a: T, b: T) -> T {
    if cond { a } else { b }
}

/// `a` where `cond`, else `b`, entry by entry.
#[inline]
pub fn select_each<const R: usize, const C: usize>(
    cond: bool,
    a: &SMatrix<f32, R, C>,
    b: &SMatrix<f32, R, C>,
) -> SMatrix<f32, R, C> {
    a.zip_map(b, |x, y| if cond { x } else { y })
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::critic::QuadraticCritic;
    use adaptrack::{Algorithm, presets};

    fn check<const D: usize>() {
        let settings = presets::robust_learning::<f32>(Algorithm::Modified).critic;
        let h =
            SMatrix::<f32, D, D>::from_fn(|i, j| if i == j { 2.0 + i as f32 } else { 0.1 * (i + j) as f32 });
        let z = SVector::<f32, D>::from_fn(|i, _| 0.3 * i as f32 - 0.7);
        let zn = SVector::<f32, D>::from_fn(|i, _| 0.5 - 0.2 * i as f32);
        let core = QuadraticCritic::new(h).step(&settings, 1.0, &z, &zn, 0.25);
        let (m, td) = step_upper(&h, settings.rate, settings.normalized, settings.discount, &z, &zn, 0.25);
        assert!((td - core.td_error).abs() <= 1e-5 * (1.0 + td.abs()), "{td} vs {}", core.td_error);
        assert!((m - core.matrix).abs().max() <= 1e-5, "{m} vs {}", core.matrix);
        assert_eq!(m, m.transpose());
    }

    #[test]
    fn upper_triangle_step_matches_the_core() {
        check::<4>();
        check::<6>();
        check::<8>();
    }

    #[test]
    fn greedy_gain_for_one_control_matches_the_core_bit_for_bit() {
        let h = SMatrix::<f32, 6, 6>::from_fn(|i, j| if i == j { 1.5 } else { 0.01 * (1 + i * j) as f32 });
        let (g, ok) = QuadraticCritic::new(h).greedy_gain::<5, 1>(1e-8);
        assert_eq!(greedy_gain_one::<5, 6>(&h, 1e-8), (g, ok));
        assert!(!greedy_gain_one::<5, 6>(&h, 2.0).1);
    }

    #[test]
    fn within_alone_rejects_what_finite_and_within_reject() {
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 2e12] {
            let mut m = SMatrix::<f32, 3, 3>::identity();
            m[(1, 2)] = bad;
            assert_eq!(all_within(&m, 1e12), all_finite(&m) & all_within(&m, 1e12));
            assert!(!all_within(&m, 1e12));
        }
        assert!(all_within(&SMatrix::<f32, 3, 3>::identity(), 1e12));
    }
}
