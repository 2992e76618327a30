//! Closed-loop poles as the paper's pole table computes them: the eigenvalues `lambda` of
//! `A + B K` (optimizer gains only, `u = +K x`), mapped to continuous time by `s = ln(lambda)/Ts`.

use nalgebra::{Complex, RowSVector};

use crate::linalg::eigenvalues;
use crate::plant::{Drift, Input};

/// Maps discrete eigenvalues to continuous-time poles, `s = ln(lambda) / ts`, sorted.
pub fn discrete_to_continuous(lambdas: &[Complex<f64>], ts: f64) -> Vec<Complex<f64>> {
    let mut s: Vec<Complex<f64>> = lambdas.iter().map(|l| l.ln() / ts).collect();
    s.sort_by(|p, q| p.re.total_cmp(&q.re).then(p.im.total_cmp(&q.im)));
    s
}

/// Continuous-time poles of `A + B K` at sample time `ts`.
pub fn closed_loop_poles(a: &Drift, b: &Input, k: &[f64; 5], ts: f64) -> Vec<Complex<f64>> {
    let gain = RowSVector::<f64, 5>::from_row_slice(k);
    discrete_to_continuous(&eigenvalues(&(a + b * gain)), ts)
}

/// Poles as `[re, im]` pairs (for JSON).
pub fn as_pairs(poles: &[Complex<f64>]) -> Vec<[f64; 2]> {
    poles.iter().map(|p| [p.re, p.im]).collect()
}

/// A pole list as text, e.g. `-0.2712 +- 0.9071i, -0.5011`.
pub fn describe(poles: &[Complex<f64>]) -> String {
    let mut parts = Vec::new();
    for p in poles {
        if p.im < -1e-9 {
            continue; // printed with its conjugate
        }
        if p.im > 1e-9 {
            parts.push(format!("{:.4} +- {:.4}i", p.re, p.im));
        } else {
            parts.push(format!("{:.4}", p.re));
        }
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::paper_matrices;

    #[test]
    fn zero_gain_gives_the_open_loop() {
        let (a, b) = paper_matrices();
        let closed = closed_loop_poles(&a, &b, &[0.0; 5], 1e-3);
        let open = discrete_to_continuous(&eigenvalues(&a), 1e-3);
        assert_eq!(closed.len(), 5);
        for (c, o) in closed.iter().zip(&open) {
            assert!((c - o).norm() < 1e-9);
        }
    }

    #[test]
    fn describe_pairs_conjugates() {
        let p = [Complex::new(-1.0, -2.0), Complex::new(-1.0, 2.0), Complex::new(-3.0, 0.0)];
        assert_eq!(describe(&p), "-1.0000 +- 2.0000i, -3.0000");
    }
}
