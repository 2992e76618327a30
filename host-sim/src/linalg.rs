//! Matrix exponential and logarithm for the small real matrices of the plant model (host only).
//!
//! `expm` is scaling and squaring with a Taylor series; `logm` is inverse scaling and squaring
//! (Denman–Beavers square roots until the matrix is close to I, then the series of
//! `log(I + Y)`). Both are accurate to a few ulps for the near-identity discrete models here, which
//! the tests check by round trips.

use nalgebra::{Complex, SMatrix};

/// `e^A` for a D x D matrix.
pub fn expm<const D: usize>(a: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
    let (squarings, scale) = expm_scaling(a);
    let x = a * scale;
    let mut term = SMatrix::<f64, D, D>::identity();
    let mut sum = term;
    for k in 1..=24 {
        term = term * x / k as f64;
        sum += term;
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}

/// The scaling of [`expm`]: how many squarings, and the factor `2^-squarings` that brings the
/// 1-norm (largest absolute column sum) of `a` to 1/2 or below.
pub fn expm_scaling<const D: usize>(a: &SMatrix<f64, D, D>) -> (u32, f64) {
    let norm = a.abs().row_sum().max();
    let mut squarings = 0u32;
    let mut scale = 1.0;
    while norm * scale > 0.5 {
        scale *= 0.5;
        squarings += 1;
    }
    (squarings, scale)
}

/// The principal logarithm of a D x D matrix with no eigenvalues on the closed negative real axis.
/// Returns None if a square root iteration fails to converge or a matrix is singular.
pub fn logm<const D: usize>(a: &SMatrix<f64, D, D>) -> Option<SMatrix<f64, D, D>> {
    let identity = SMatrix::<f64, D, D>::identity();
    let mut x = *a;
    let mut roots = 0u32;
    while (x - identity).abs().row_sum().max() > 0.25 {
        x = sqrtm(&x)?;
        roots += 1;
        if roots > 60 {
            return None;
        }
    }
    // log(I + Y) = Y - Y^2/2 + Y^3/3 - ...
    let y = x - identity;
    let mut power = y;
    let mut sum = y;
    for k in 2..=80 {
        power *= y;
        let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
        sum += power * (sign / k as f64);
    }
    Some(sum * 2f64.powi(roots as i32))
}

/// The principal square root by the Denman–Beavers iteration.
fn sqrtm<const D: usize>(a: &SMatrix<f64, D, D>) -> Option<SMatrix<f64, D, D>> {
    let mut y = *a;
    let mut z = SMatrix::<f64, D, D>::identity();
    for _ in 0..100 {
        let y_inv = y.try_inverse()?;
        let z_inv = z.try_inverse()?;
        let y_next = (y + z_inv) * 0.5;
        let z_next = (z + y_inv) * 0.5;
        let change = (y_next - y).abs().max();
        y = y_next;
        z = z_next;
        if change < 1e-15 * (1.0 + y.abs().max()) {
            return Some(y);
        }
    }
    None
}

/// The eigenvalues of a real square matrix, sorted by real part then imaginary part.
pub fn eigenvalues<const D: usize>(a: &SMatrix<f64, D, D>) -> Vec<Complex<f64>> {
    let dynamic = nalgebra::DMatrix::from_fn(D, D, |i, j| a[(i, j)]);
    let mut values: Vec<Complex<f64>> = dynamic.complex_eigenvalues().iter().copied().collect();
    values.sort_by(|p, q| p.re.total_cmp(&q.re).then(p.im.total_cmp(&q.im)));
    values
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2;

    #[test]
    fn expm_of_a_rotation_generator() {
        let a = Matrix2::new(0.0, -1.0, 1.0, 0.0) * std::f64::consts::FRAC_PI_2;
        let e = expm(&a);
        assert!((e - Matrix2::new(0.0, -1.0, 1.0, 0.0)).abs().max() < 1e-14);
    }

    #[test]
    fn logm_inverts_expm() {
        let a = Matrix2::new(-0.3, 2.0, -1.0, -22.0) * 0.01;
        let back = logm(&expm(&a)).unwrap();
        assert!((back - a).abs().max() < 1e-14);
        // A matrix far from I needs square roots first.
        let far = Matrix2::new(-0.3, 2.0, -1.0, -2.0);
        let back = logm(&expm(&far)).unwrap();
        assert!((back - far).abs().max() < 1e-12, "{back}");
    }

    #[test]
    fn eigenvalues_sorted() {
        let ev = eigenvalues(&Matrix2::new(0.0, 1.0, -1.0, 0.0));
        assert_eq!(ev.len(), 2);
        assert!((ev[0].im + 1.0).abs() < 1e-12 && (ev[1].im - 1.0).abs() < 1e-12);
    }
}

/// Solves the discounted discrete algebraic Riccati equation
/// `P = Q + g A^T P A - g^2 A^T P B (R + g B^T P B)^{-1} B^T P A` (g the discount) by the
/// structure-preserving doubling algorithm on `sqrt(g) A`, `sqrt(g) B`. Returns P, or None if the
/// iteration does not converge in 200 doublings or meets a singular matrix.
pub fn dare(
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DMatrix<f64>,
    q: &nalgebra::DMatrix<f64>,
    r: &nalgebra::DMatrix<f64>,
    discount: f64,
) -> Option<nalgebra::DMatrix<f64>> {
    let n = a.nrows();
    let s = discount.sqrt();
    let mut ak = a * s;
    let bs = b * s;
    let mut gk = &bs * r.clone().try_inverse()? * bs.transpose();
    let mut hk = q.clone();
    let identity = nalgebra::DMatrix::<f64>::identity(n, n);
    for _ in 0..200 {
        let w = (&identity + &gk * &hk).try_inverse()?;
        let a_next = &ak * &w * &ak;
        let g_next = &gk + &ak * &w * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w * &ak;
        let change = (&h_next - &hk).abs().max() / (1.0 + h_next.abs().max());
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change < 1e-14 {
            let p = (&hk + hk.transpose()) * 0.5;
            return Some(p);
        }
    }
    None
}

/// The gain of the discounted LQR for P from [`dare`]: `u = K x`,
/// `K = -(R + g B^T P B)^{-1} g B^T P A`.
pub fn lqr_gain(
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DMatrix<f64>,
    r: &nalgebra::DMatrix<f64>,
    p: &nalgebra::DMatrix<f64>,
    discount: f64,
) -> Option<nalgebra::DMatrix<f64>> {
    let s = (r + b.transpose() * p * b * discount).try_inverse()?;
    Some(-(s * b.transpose() * p * a * discount))
}

/// The residual of [`dare`]'s equation for P, relative to the largest entry of P.
pub fn dare_residual(
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DMatrix<f64>,
    q: &nalgebra::DMatrix<f64>,
    r: &nalgebra::DMatrix<f64>,
    p: &nalgebra::DMatrix<f64>,
    discount: f64,
) -> f64 {
    let g = discount;
    let inner = (r + b.transpose() * p * b * g).try_inverse().unwrap_or_else(|| r.clone() * f64::NAN);
    let rhs = q + a.transpose() * p * a * g - a.transpose() * p * b * inner * b.transpose() * p * a * (g * g);
    (rhs - p).abs().max() / (1.0 + p.abs().max())
}

#[cfg(test)]
mod dare_tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn scalar_dare_matches_the_analytic_solution() {
        // b^2 P^2 + (r - q b^2 - a^2 r) P - q r = 0 (undiscounted).
        let (a, b, q, r): (f64, f64, f64, f64) = (1.2, 0.5, 2.0, 0.3);
        let c = r - q * b * b - a * a * r;
        let analytic = (-c + (c * c + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        let m = |x: f64| DMatrix::from_element(1, 1, x);
        let p = dare(&m(a), &m(b), &m(q), &m(r), 1.0).unwrap();
        assert!((p[(0, 0)] - analytic).abs() < 1e-10 * analytic, "{} vs {analytic}", p[(0, 0)]);
        // And the gain stabilises the unstable plant.
        let k = lqr_gain(&m(a), &m(b), &m(r), &p, 1.0).unwrap()[(0, 0)];
        assert!((a + b * k).abs() < 1.0);
    }

    #[test]
    fn discounted_dare_has_a_small_residual() {
        let a = DMatrix::from_row_slice(3, 3, &[1.0, 0.01, 0.0, 0.0, 1.0, 0.01, 0.0, 0.0, 0.99]);
        let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 0.01]);
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 0.0, 0.0]));
        let r = DMatrix::from_element(1, 1, 0.1);
        let p = dare(&a, &b, &q, &r, 0.999).unwrap();
        assert!(dare_residual(&a, &b, &q, &r, &p, 0.999) < 1e-10);
    }
}
