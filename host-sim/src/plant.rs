//! Plant models behind one small trait: the paper's discrete flexible-wing model, its continuous
//! form recovered by matrix logarithm and re-discretised by zero-order hold at any Ts, and the
//! uncertain plant whose continuous matrices are perturbed every tick.

use nalgebra::{Complex, SMatrix, SVector};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::linalg::{eigenvalues, expm, expm_scaling, logm};

/// The wing's state `[v_l, p, r, phi, psi]` (SI units, rad).
pub type State = SVector<f64, 5>;
/// A 5 x 5 drift matrix.
pub type Drift = SMatrix<f64, 5, 5>;
/// A 5 x 1 input matrix.
pub type Input = SVector<f64, 5>;

/// A sampled plant driven by one command.
pub trait Plant {
    /// The current state.
    fn state(&self) -> State;
    /// Advances one sample with the command `u`.
    fn step(&mut self, u: f64);
    /// The discrete matrices used by the last step (or, before any step, the nominal ones).
    fn matrices(&self) -> (Drift, Input);
}

/// The paper's printed discrete model at Ts = 1 ms.
pub fn paper_matrices() -> (Drift, Input) {
    let a = Drift::from_fn(|i, j| flexwing::A_PAPER[i][j]);
    let b = Input::from_fn(|i, _| flexwing::B_PAPER[i]);
    (a, b)
}

/// The paper's initial state.
pub fn paper_initial_state() -> State {
    State::from(flexwing::X0_PAPER)
}

/// The paper's model at Ts = 1 ms, stepped with exactly the arithmetic of [`flexwing::step`]
/// (the same as the firmware's simulated wing).
#[derive(Clone, Debug)]
pub struct PaperWing {
    wing: flexwing::Wing,
}

impl PaperWing {
    /// The model from the initial state `x0`.
    pub fn new(x0: State) -> Self {
        let x0 = [x0[0], x0[1], x0[2], x0[3], x0[4]];
        Self { wing: flexwing::Wing::new(flexwing::A_PAPER, flexwing::B_PAPER, x0) }
    }
}

impl Plant for PaperWing {
    fn state(&self) -> State {
        State::from(self.wing.state())
    }
    fn step(&mut self, u: f64) {
        self.wing.step(u);
    }
    fn matrices(&self) -> (Drift, Input) {
        paper_matrices()
    }
}

/// The continuous-time wing `x' = A_c x + B_c u`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContinuousWing {
    /// Drift matrix A_c.
    pub a: Drift,
    /// Input matrix B_c.
    pub b: Input,
}

impl ContinuousWing {
    /// Recovers the continuous model from a zero-order-hold discretisation at `ts`: the logarithm
    /// of the augmented matrix `[[A, B], [0, 1]]` is `ts [[A_c, B_c], [0, 0]]`.
    pub fn from_discrete(a: &Drift, b: &Input, ts: f64) -> Option<Self> {
        let augmented = augment(a, b, 1.0);
        let log = logm(&augmented)? / ts;
        Some(Self { a: Drift::from_fn(|i, j| log[(i, j)]), b: Input::from_fn(|i, _| log[(i, 5)]) })
    }

    /// The paper's model, recovered from its printed discrete matrices at 1 ms.
    pub fn paper() -> Self {
        let (a, b) = paper_matrices();
        // The printed A is close to I (its logarithm exists): recovery cannot fail.
        Self::from_discrete(&a, &b, flexwing::TS_PAPER)
            .unwrap_or(Self { a: (a - Drift::identity()) / 1e-3, b })
    }

    /// Zero-order-hold discretisation at `ts`: `expm(ts [[A_c, B_c], [0, 0]])`, bit for bit the
    /// value of [`expm`] (see [`zoh_exponential`]).
    pub fn discretize(&self, ts: f64) -> (Drift, Input) {
        zoh_exponential(&(augment(&self.a, &self.b, 0.0) * ts))
    }

    /// Continuous-time poles (eigenvalues of A_c).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        eigenvalues(&self.a)
    }
}

fn augment(a: &Drift, b: &Input, corner: f64) -> SMatrix<f64, 6, 6> {
    SMatrix::<f64, 6, 6>::from_fn(|i, j| match (i < 5, j < 5) {
        (true, true) => a[(i, j)],
        (true, false) => b[i],
        (false, true) => 0.0,
        (false, false) => corner,
    })
}

/// The top five rows of a 6 x 6 matrix, row by row.
type Rows = [[f64; 6]; 5];

/// `expm(x)` for an augmented `x = ts [[A_c, B_c], [0, 0]]`, returned as its blocks `(A, B)`, with
/// every floating-point operation of [`expm`] that can change a bit of them, in the same order, so
/// the result is the same to the last bit (the tests check it on perturbed models), at about half
/// the cost (the uncertain scenario discretises every tick). Three things differ:
///
/// - the bottom row is not computed: a term's top rows never read it, and with `x`'s bottom row
///   zero the sum's is `[0, 0, 0, 0, 0, 1]` exactly (what the squarings read);
/// - the terms too small to change the sum are not added: once every later term's entries are
///   under a quarter of an ulp of the sum's, adding them would leave it as it is, so the series
///   stops there instead of after its 24 terms (13 to 16 at 5 ms). A later term's entry in row i,
///   column j is at most `2 rho_i c_j / (k + 1)` (`rho_i` the row's absolute sum in term k, `c_j`
///   the largest `|x|` in column j, while `x`'s row sums are at most `k + 2`; the 2 covers rounding);
/// - a division by a power of two is a multiplication by its inverse, which rounds the same.
///
/// A non-finite `x`, or one whose bottom row is not zero, goes through [`expm`] itself.
pub fn zoh_exponential(x: &SMatrix<f64, 6, 6>) -> (Drift, Input) {
    let blocks =
        |e: &SMatrix<f64, 6, 6>| (Drift::from_fn(|i, j| e[(i, j)]), Input::from_fn(|i, _| e[(i, 5)]));
    let bottom_zero = (0..6).all(|j| x[(5, j)] == 0.0 && x[(5, j)].is_sign_positive());
    if !bottom_zero || !x.iter().all(|v| v.is_finite()) {
        return blocks(&expm(x));
    }
    let (squarings, scale) = expm_scaling(x);
    let xs = x * scale;
    let xr: [[f64; 6]; 6] = std::array::from_fn(|m| std::array::from_fn(|j| xs[(m, j)]));
    let column_max: [f64; 6] =
        std::array::from_fn(|j| xr.iter().fold(0.0, |c: f64, row| c.max(row[j].abs())));
    let row_sum_max = xr.iter().fold(0.0, |r: f64, row| r.max(row.iter().map(|v| v.abs()).sum()));
    // Below a quarter of an ulp of |s|: 2^-55 |s|.
    let quarter_ulp = 2f64.powi(-55);
    let mut term: Rows = std::array::from_fn(|i| std::array::from_fn(|j| f64::from(i == j)));
    let mut sum = term;
    for k in 1..=24 {
        let divisor = k as f64;
        // Dividing by a power of two is multiplying by its exact inverse (both round the same
        // quotient).
        let inverse = (k as u32).is_power_of_two().then(|| 1.0 / divisor);
        for t in term.iter_mut() {
            // nalgebra's order: the product with row m = 0 of x, then m = 1, ..., 5 added to it.
            let mut next = xr[0].map(|x0| t[0] * x0);
            for (tm, xm) in t.iter().zip(&xr).skip(1) {
                for (r, xmj) in next.iter_mut().zip(xm) {
                    *r += tm * xmj;
                }
            }
            match inverse {
                Some(f) => next.iter_mut().for_each(|r| *r *= f),
                None => next.iter_mut().for_each(|r| *r /= divisor),
            }
            *t = next;
        }
        for (s, t) in sum.iter_mut().zip(&term) {
            for (sj, tj) in s.iter_mut().zip(t) {
                *sj += tj;
            }
        }
        // The series has always needed more than 8 terms here; the rows with the smallest
        // entries (the angles') are checked first, as they are the last to settle.
        if (8..24).contains(&k) && row_sum_max <= (k + 2) as f64 {
            let bound = (k + 1) as f64 * quarter_ulp;
            let negligible = [4, 3, 2, 1, 0].iter().all(|&i| {
                let rho: f64 = term[i].iter().map(|v| v.abs()).sum();
                rho == 0.0 || column_max.iter().zip(&sum[i]).all(|(c, sj)| 2.0 * rho * c <= bound * sj.abs())
            });
            if negligible {
                break;
            }
        }
    }
    if squarings == 0 {
        return (Drift::from_fn(|i, j| sum[i][j]), Input::from_fn(|i, _| sum[i][5]));
    }
    let mut full = SMatrix::<f64, 6, 6>::from_fn(|i, j| if i < 5 { sum[i][j] } else { f64::from(j == 5) });
    for _ in 0..squarings {
        full = full * full;
    }
    blocks(&full)
}

/// A linear discrete model at any sample time (the continuous wing re-discretised).
#[derive(Clone, Debug)]
pub struct DiscreteWing {
    a: Drift,
    b: Input,
    x: State,
}

impl DiscreteWing {
    /// The wing discretised at `ts` from the initial state `x0`.
    pub fn new(model: &ContinuousWing, ts: f64, x0: State) -> Self {
        let (a, b) = model.discretize(ts);
        Self { a, b, x: x0 }
    }
}

impl Plant for DiscreteWing {
    fn state(&self) -> State {
        self.x
    }
    fn step(&mut self, u: f64) {
        self.x = self.a * self.x + self.b * u;
    }
    fn matrices(&self) -> (Drift, Input) {
        (self.a, self.b)
    }
}

/// The uncertain plant of docs/DESIGN.md: every tick each non-zero entry of A_c and each entry of B_c
/// is scaled by `(1 + d)`, `d ~ N(0, 1/6)` clipped to +-0.5, and the result discretised at Ts.
#[derive(Clone, Debug)]
pub struct UncertainWing {
    nominal: ContinuousWing,
    ts: f64,
    x: State,
    rng: ChaCha8Rng,
    last: (Drift, Input),
}

/// Entries of A_c smaller than this (relative to its largest) count as structural zeros.
const STRUCTURAL_ZERO: f64 = 1e-9;

impl UncertainWing {
    /// The perturbed wing at `ts` from `x0`, its perturbations drawn from `rng`.
    pub fn new(nominal: ContinuousWing, ts: f64, x0: State, rng: ChaCha8Rng) -> Self {
        let last = nominal.discretize(ts);
        Self { nominal, ts, x: x0, rng, last }
    }

    fn perturbation(rng: &mut ChaCha8Rng) -> f64 {
        let normal = Normal::new(0.0, 1.0 / 6.0).unwrap_or_else(|_| unreachable!("constant parameters"));
        let d: f64 = normal.sample(rng);
        d.clamp(-0.5, 0.5)
    }

    /// The continuous model with one draw of perturbations.
    pub fn perturbed(&mut self) -> ContinuousWing {
        let scale = self.nominal.a.abs().max();
        let mut a = self.nominal.a;
        for v in a.iter_mut() {
            if v.abs() > STRUCTURAL_ZERO * scale {
                *v *= 1.0 + Self::perturbation(&mut self.rng);
            }
        }
        let mut b = self.nominal.b;
        for v in b.iter_mut() {
            *v *= 1.0 + Self::perturbation(&mut self.rng);
        }
        ContinuousWing { a, b }
    }
}

impl Plant for UncertainWing {
    fn state(&self) -> State {
        self.x
    }
    fn step(&mut self, u: f64) {
        let model = self.perturbed();
        self.last = model.discretize(self.ts);
        self.x = self.last.0 * self.x + self.last.1 * u;
    }
    fn matrices(&self) -> (Drift, Input) {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn recovered_model_rediscretised_at_1ms_reproduces_the_paper() {
        let model = ContinuousWing::paper();
        let (a, b) = model.discretize(1e-3);
        let (pa, pb) = paper_matrices();
        let worst = (a - pa).abs().max().max((b - pb).abs().max());
        assert!(worst < 1e-9, "worst difference {worst:e}");
    }

    #[test]
    fn open_loop_poles_are_those_of_the_printed_matrices_not_the_paper_table() {
        let poles = ContinuousWing::paper().poles();
        let has = |re: f64, im: f64, tol: f64| {
            poles.iter().any(|p| (p.re - re).abs() < tol && (p.im - im).abs() < tol)
        };
        // The eigenvalues of the printed A (docs/REPRODUCTION.md), to 1e-4: 0,
        // -0.27121 +- 0.90706i, -0.50107, -22.60958.
        assert!(has(0.0, 0.0, 1e-9), "{poles:?}");
        assert!(has(-0.27121, 0.90706, 1e-4) && has(-0.27121, -0.90706, 1e-4), "{poles:?}");
        assert!(has(-0.50107, 0.0, 1e-4), "{poles:?}");
        assert!(has(-22.60958, 0.0, 1e-4), "{poles:?}");
        // The paper's table (-0.2752 +- 0.8834i, -0.5088, -22.5902) is not what its matrices give.
        assert!(!has(-0.2752, 0.8834, 1e-3) && !has(-0.5088, 0.0, 1e-3) && !has(-22.5902, 0.0, 1e-3));
    }

    #[test]
    fn paper_wing_steps_like_the_matrices() {
        let mut w = PaperWing::new(paper_initial_state());
        let (a, b) = paper_matrices();
        let expected = a * paper_initial_state() + b * 2.0;
        w.step(2.0);
        assert!((w.state() - expected).abs().max() < 1e-12);
    }

    #[test]
    fn uncertain_wing_is_seeded_and_perturbs() {
        let run = |seed| {
            let mut w = UncertainWing::new(
                ContinuousWing::paper(),
                0.005,
                paper_initial_state(),
                ChaCha8Rng::seed_from_u64(seed),
            );
            for _ in 0..10 {
                w.step(0.1);
            }
            (w.state(), w.matrices())
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3).0, run(4).0);
        let nominal = ContinuousWing::paper().discretize(0.005);
        assert_ne!(run(3).1.0, nominal.0);
    }

    #[test]
    fn the_discretisation_is_expm_to_the_last_bit() {
        let expm_blocks = |m: &ContinuousWing, ts: f64| {
            let e = expm(&(augment(&m.a, &m.b, 0.0) * ts));
            (Drift::from_fn(|i, j| e[(i, j)]), Input::from_fn(|i, _| e[(i, 5)]))
        };
        let bits = |(a, b): (Drift, Input)| a.iter().chain(b.iter()).map(|v| v.to_bits()).collect::<Vec<_>>();
        let nominal = ContinuousWing::paper();
        let zero = ContinuousWing { a: Drift::zeros(), b: Input::zeros() };
        let no_input = ContinuousWing { a: nominal.a, b: Input::zeros() };
        let mut models = vec![nominal, zero, no_input, ContinuousWing { a: nominal.a * 3.0, b: -nominal.b }];
        let mut wing =
            UncertainWing::new(nominal, 0.005, paper_initial_state(), ChaCha8Rng::seed_from_u64(9));
        models.extend((0..200).map(|_| wing.perturbed()));
        // Up to 5 ms no squaring; 50 ms and 1 s square the series.
        for ts in [1e-3, 5e-3, 0.02, 0.05, 0.2, 1.0] {
            for m in &models {
                assert_eq!(bits(m.discretize(ts)), bits(expm_blocks(m, ts)), "ts {ts}, model {m:?}");
            }
        }
        // Non-finite models go through expm itself.
        let mut bad = nominal;
        bad.a[(1, 1)] = f64::NAN;
        assert!(bad.discretize(0.005).0.iter().any(|v| v.is_nan()));
    }
}
