//! Matrix exponential and logarithm for the small real matrices of the plant model (host only).
//!
//! `expm` is scaling and squaring with a Taylor series; `logm` is inverse scaling and squaring
//! (Denman–Beavers square roots until the matrix is close to I, then the series of
//! `log(I + Y)`). Both are accurate to a few ulps for the near-identity discrete models here, which
//! the tests check by round trips.

use nalgebra::{Complex, SMatrix};

/// `e^A` for a D x D matrix.
pub fn expm<const D: usize>(a: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
    let norm = a.abs().row_sum().max();
    let mut squarings = 0u32;
    let mut scale = 1.0;
    while norm * scale > 0.5 {
        scale *= 0.5;
        squarings += 1;
    }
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
