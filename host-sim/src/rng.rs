//! The seeded random streams of a run: one per purpose ([`Stream`]), so that every controller
//! sees the same plant, faults and learning-rate draws for a seed whatever it does with the
//! other streams. The bottom layer of the simulator: it uses nothing else of the crate.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Seeded random streams, one per purpose, so that every controller sees the same plant for a
/// seed whatever it does with the other streams.
#[derive(Clone, Copy, Debug)]
pub enum Stream {
    /// Plant perturbations.
    Plant = 1,
    /// Learning-rate scales.
    Rates = 2,
    /// Probing noise.
    Probing = 3,
    /// Injected faults.
    Faults = 4,
    /// Random initial conditions.
    InitialState = 5,
}

/// The random stream `stream` of `seed`.
pub fn rng(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream as u64);
    r
}
