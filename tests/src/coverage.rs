//! What a property test reached: every tick's [`Status`] is counted into the paths it took
//! (learned, saturated, an update rejected by a health check, an input or command fault, ...), so
//! that a property test can assert its own coverage: a property that holds on ticks that never
//! reach the arithmetic proves little (issue 17: over 15,472 ticks of the old float properties only
//! 5 learned).
//!
//! [`run_cases`] runs a seeded proptest strategy case by case (a [`TestRunner`] with a fixed seed
//! and no failure persistence: every run draws the same cases) and returns the coverage of all
//! passing cases; [`Coverage::require`] fails the test when a path's share is below its minimum.

use std::cell::RefCell;

use adaptrack::Status;
use proptest::strategy::Strategy;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};

/// A path of the tick, recognised from its status flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path {
    /// Learning ran (no `LEARNING_SKIPPED`).
    Learned,
    /// The command was clipped to the actuator limits (`SATURATED`).
    Saturated,
    /// A critic or actor update was refused by a health check ([`Status::REJECTIONS`]).
    Rejected,
    /// An input or command fault ([`Status::FAULTS`]).
    Fault,
    /// Fixed point: an operation overflowed its format (`FIXED_NAR`).
    FixedSaturated,
    /// Q-learning LQT: a window's gain was adopted.
    Adopted,
    /// Q-learning LQT: a window's gain was refused.
    Refused,
    /// Q-learning LQT: a gain on trial was reverted.
    Reverted,
    /// Q-learning LQT: a window was not excited enough.
    ExcitationLow,
}

impl Path {
    /// Every path, in the order of [`Coverage::summary`].
    pub const ALL: [Path; 9] = [
        Path::Learned,
        Path::Saturated,
        Path::Rejected,
        Path::Fault,
        Path::FixedSaturated,
        Path::Adopted,
        Path::Refused,
        Path::Reverted,
        Path::ExcitationLow,
    ];

    /// Its name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Path::Learned => "learned",
            Path::Saturated => "saturated",
            Path::Rejected => "rejected",
            Path::Fault => "fault",
            Path::FixedSaturated => "fixed-saturated",
            Path::Adopted => "adopted",
            Path::Refused => "refused",
            Path::Reverted => "reverted",
            Path::ExcitationLow => "excitation-low",
        }
    }

    /// Whether a tick with status `s` took this path.
    pub fn taken(self, s: Status) -> bool {
        match self {
            Path::Learned => !s.contains(Status::LEARNING_SKIPPED),
            Path::Saturated => s.contains(Status::SATURATED),
            Path::Rejected => s.intersects(Status::REJECTIONS),
            Path::Fault => s.is_fault(),
            Path::FixedSaturated => s.contains(Status::FIXED_NAR),
            Path::Adopted => s.contains(Status::GAIN_ADOPTED),
            Path::Refused => s.contains(Status::GAIN_REFUSED),
            Path::Reverted => s.contains(Status::GAIN_REVERTED),
            Path::ExcitationLow => s.contains(Status::EXCITATION_LOW),
        }
    }
}

/// Counts of ticks per path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Coverage {
    ticks: u64,
    hits: [u64; Path::ALL.len()],
}

impl Coverage {
    /// Counts one tick.
    pub fn record(&mut self, s: Status) {
        self.ticks += 1;
        for (hit, path) in self.hits.iter_mut().zip(Path::ALL) {
            *hit += u64::from(path.taken(s));
        }
    }

    /// Adds another count to this one.
    pub fn merge(&mut self, other: &Coverage) {
        self.ticks += other.ticks;
        for (hit, more) in self.hits.iter_mut().zip(other.hits) {
            *hit += more;
        }
    }

    /// Ticks counted.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Ticks that took `path`.
    pub fn hits(&self, path: Path) -> u64 {
        Path::ALL.iter().zip(self.hits).find(|(p, _)| **p == path).map_or(0, |(_, h)| h)
    }

    /// The share of the ticks that took `path` (0 with no ticks).
    pub fn share(&self, path: Path) -> f64 {
        if self.ticks == 0 { 0.0 } else { self.hits(path) as f64 / self.ticks as f64 }
    }

    /// One line: the ticks and each path's count and share.
    pub fn summary(&self) -> String {
        let paths: Vec<String> = Path::ALL
            .iter()
            .map(|p| format!("{} {} ({:.3} %)", p.name(), self.hits(*p), 100.0 * self.share(*p)))
            .collect();
        format!("{} ticks: {}", self.ticks, paths.join(", "))
    }

    /// Prints the summary under `what` and panics unless every path reaches its minimum share.
    pub fn require(&self, what: &str, minimum: &[(Path, f64)]) {
        println!("coverage of {what}: {}", self.summary());
        let short: Vec<String> = minimum
            .iter()
            .filter(|(p, min)| self.share(*p) < *min)
            .map(|(p, min)| format!("{} {:.4} % < {:.4} %", p.name(), 100.0 * self.share(*p), 100.0 * min))
            .collect();
        assert!(
            short.is_empty(),
            "{what} does not reach its coverage: {} ({})",
            short.join(", "),
            self.summary()
        );
    }
}

/// Counts a property test accumulates over its cases.
pub trait Tally: Default {
    /// Adds another case's counts to these.
    fn merge(&mut self, other: &Self);
}

impl Tally for Coverage {
    fn merge(&mut self, other: &Coverage) {
        Coverage::merge(self, other);
    }
}

impl<const K: usize> Tally for [u64; K]
where
    [u64; K]: Default,
{
    fn merge(&mut self, other: &Self) {
        for (a, b) in self.iter_mut().zip(other) {
            *a += b;
        }
    }
}

/// Runs `cases` cases of `strategy` drawn from the fixed seed `seed` (no failure persistence, so
/// every run draws the same cases); `body` checks one case and counts what it reached (a
/// [`Coverage`] of its ticks, or any [`Tally`]). Panics on the first failing case (after
/// shrinking); returns the counts of all cases.
pub fn run_cases<S: Strategy, A: Tally>(
    cases: u32,
    seed: u64,
    strategy: S,
    body: impl Fn(S::Value, &mut A) -> Result<(), TestCaseError>,
) -> A {
    let config = Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        max_shrink_iters: 64,
        ..Config::default()
    };
    let total = RefCell::new(A::default());
    let mut runner = TestRunner::new(config);
    let result = runner.run(&strategy, |value| {
        let mut case = A::default();
        body(value, &mut case)?;
        Tally::merge(&mut *total.borrow_mut(), &case);
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    total.into_inner()
}
