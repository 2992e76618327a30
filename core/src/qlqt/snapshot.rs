//! Persisting what the learner has learned: its gains, the supervisor's state and the probing
//! schedule, in a fixed-size, checked byte image (the evaluation window in progress is not kept:
//! a restored learner starts a new one).
//!
//! Layout (little-endian): magic `b"ADQL"`, format version (u16), scalar tag, sizes N, NR, NI
//! (one byte each), flags (bit 0 engaged, bit 1 engaged with the good gain, bit 2 on trial, bit 3
//! built behind a fallback controller: a restore into the other kind is refused, bit 4 the gain
//! settled; an image written before bit 4 existed restores as not settled), the
//! FNV-1a hash of the configuration (u32), the probing generator's state (u32), then the gain in
//! force and the good gain (NS scalars each, scaled units), the good cost, the probing
//! amplitude and the discount's forgetting `1 - gamma` in force (the annealing's progress), and a CRC-32 of everything before it. [`QLearner::restore`] checks all of it and
//! the health of every value, and leaves the learner untouched on any failure.
//!
//! ```
//! use adaptrack::qlqt::LearnerConfig;
//! use nalgebra::SVector;
//! type Learner = adaptrack::learner_type!(f32, 1, 1, 0);
//! let config = LearnerConfig::<f32, 1, 1, 0>::builder(0.01, 0).build()?;
//! let mut learner = Learner::try_new(config)?;
//! learner.tick(&SVector::<f32, 1>::new(0.5), 1.0);
//! let mut image = [0u8; Learner::SNAPSHOT_LEN];
//! learner.snapshot(&mut image).unwrap();
//! let mut rebooted = Learner::try_new(config)?;
//! rebooted.restore(&image).unwrap();
//! assert_eq!(rebooted.gain(), learner.gain());
//! image[20] ^= 1;
//! assert!(rebooted.restore(&image).is_err());
//! # Ok::<(), adaptrack::ConfigError>(())
//! ```

use super::evaluation::Evaluation;
use crate::Scalar;

use super::QLearner;
use super::supervisor::Supervisor;
use crate::snapshot::{
    Check, ConfigHasher, ImageBytes, ImageVisitor, Reader, SnapshotError, SnapshotScalar, Writer, open_image,
    seal_image, start_image,
};

const MAGIC: [u8; 4] = *b"ADQL";
/// The learner's snapshot format version.
pub const LEARNER_SNAPSHOT_VERSION: u16 = 2;
/// Magic, version, tag, sizes, flags, a reserved byte, the hash and the generator, in bytes.
const HEADER_LEN: usize = 6 + 1 + 3 + 1 + 1 + 4 + 4;
const CRC_LEN: usize = 4;

/// The parts of a learner a snapshot holds, as copies (see [`QLearner::walk_image`]).
struct Learned<T, const NS: usize> {
    supervisor: Supervisor<T, NS>,
    rng: u32,
    amplitude: T,
    forgetting: T,
    /// The image was learned behind a fallback controller.
    behind_fallback: bool,
}

impl<
    T: Scalar + SnapshotScalar,
    const N: usize,
    const NR: usize,
    const NI: usize,
    const NS: usize,
    const NZ: usize,
    const P: usize,
    E: Evaluation<T, NS, NZ>,
> QLearner<T, N, NR, NI, NS, NZ, P, E>
{
    /// Length of a snapshot in bytes.
    pub const SNAPSHOT_LEN: usize = HEADER_LEN + (2 * NS + 3) * T::BYTES + CRC_LEN;

    fn sizes() -> [u8; 3] {
        [N as u8, NR as u8, NI as u8]
    }

    /// The FNV-1a hash of the configuration (sizes, scalar type and every field that shapes
    /// what is learned) that a snapshot records and a restore requires to match.
    pub fn config_hash(&self) -> u32 {
        let c = &self.config;
        let mut h = ConfigHasher::<T>::hasher();
        h.fixed(&[T::TAG]);
        h.fixed(&Self::sizes());
        h.value(c.sample_time);
        h.word(c.tracked_state as u32, false);
        h.values(&c.state_scale);
        for v in [
            c.reference_scale,
            c.reference_frequency,
            c.integral_scale,
            c.command_scale,
            c.tracking_weight,
            c.command_weight,
            c.integral_weight,
            c.horizon,
            c.horizon_start,
        ] {
            h.value(v);
        }
        // Gains learned one way are refused by a learner of the other (the Bellman rows' hash is
        // the one of before the model evaluation existed).
        if E::KIND != 0 {
            h.word(u32::from(E::KIND), false);
        }
        h.hash()
    }

    /// The layout of the [module docs](self) after the version: every value of the image in its
    /// order, through `v`, applied to copies of the learned parts, which it returns.
    fn walk_image(&self, v: &mut impl ImageVisitor<T>) -> Learned<T, NS> {
        let mut s = self.supervisor;
        v.fixed(&[T::TAG]);
        v.fixed(&Self::sizes());
        let flags = u8::from(s.engaged)
            | (u8::from(s.good_engaged) << 1)
            | (u8::from(s.on_trial) << 2)
            | (u8::from(self.behind_fallback) << 3)
            | (u8::from(s.settled) << 4);
        let flags = v.flags(flags, 0b1_1111);
        (s.engaged, s.good_engaged, s.on_trial) = (flags & 1 != 0, flags & 2 != 0, flags & 4 != 0);
        s.settled = flags & 16 != 0;
        v.flags(0, 0);
        v.fixed(&self.config_hash().to_le_bytes());
        let rng = v.word(self.probe.rng, true);
        let gain = Check::Within(self.config.supervisor.gain_limit);
        s.in_force = v.matrix(&s.in_force, gain);
        s.good = v.matrix(&s.good, gain);
        s.good_cost = v.scalar(s.good_cost, Check::Between(T::zero(), T::max_finite()));
        let amplitude = v.scalar(self.amplitude, Check::Between(T::zero(), self.config.probing.amplitude));
        let slowest = self.config.sample_time / self.config.horizon_start;
        let forgetting = v.scalar(self.forgetting, Check::Between(self.derived.forgetting, slowest));
        Learned { supervisor: s, rng, amplitude, forgetting, behind_fallback: flags & 8 != 0 }
    }

    /// Writes the learned state into `out`, which must be exactly [`Self::SNAPSHOT_LEN`] bytes.
    pub fn snapshot(&self, out: &mut [u8]) -> Result<(), SnapshotError> {
        let body = start_image(out, Self::SNAPSHOT_LEN, MAGIC, LEARNER_SNAPSHOT_VERSION)?;
        self.walk_image(&mut Writer::new(ImageBytes::new(body)));
        seal_image(out);
        Ok(())
    }

    /// Restores what [`Self::snapshot`] wrote, after checking length, magic, version, sizes,
    /// scalar type, configuration hash, checksum and the health of every value; on any failure
    /// the learner is untouched. On success it also [restarts](Self::restart).
    pub fn restore(&mut self, image: &[u8]) -> Result<(), SnapshotError> {
        let mut reader = Reader::new(open_image(image, Self::SNAPSHOT_LEN, MAGIC, LEARNER_SNAPSHOT_VERSION)?);
        let learned = self.walk_image(&mut reader);
        if learned.behind_fallback != self.behind_fallback {
            // Learned behind a fallback controller and restored without one, or the reverse.
            reader.mismatch();
        }
        let s = &learned.supervisor;
        // Not on trial: the gain in force is the good one.
        if !(s.on_trial | ((s.in_force == s.good) & (s.engaged == s.good_engaged))) {
            reader.invalid();
        }
        reader.verdict()?;
        self.supervisor = learned.supervisor;
        self.probe.rng = learned.rng;
        self.amplitude = learned.amplitude;
        self.forgetting = learned.forgetting;
        self.window_length = self.window_after(learned.forgetting);
        self.restart();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::qlqt::LearnerConfig;
    use nalgebra::SVector;

    /// The image and the configuration hash of a trained learner, as format version 2 writes
    /// them (the hash as its first implementation wrote it, taken before the layout became one
    /// walk; the image's checksum since the evaluation window grew with the annealed horizon,
    /// which changed what the learner has learned by tick 3000 and not the layout: 0x53cc_ad8b
    /// before, and 0x769f_f343 before the rotations' norms became correctly rounded roots).
    #[test]
    fn the_image_and_the_hash_are_those_of_format_version_2() {
        type Lag = crate::learner_type!(f64, 1, 1, 0);
        // No settled state then (it is not in the configuration hash, and it changes what the
        // learner has learned by tick 3000).
        let mut config = LearnerConfig::<f64, 1, 1, 0>::builder(0.01, 0).build().unwrap();
        config.supervisor.settle_windows = u32::MAX;
        let mut learner = Lag::try_new(config).unwrap();
        let mut x = 0.0;
        for k in 0..3000 {
            let r = learner.tick(&SVector::<f64, 1>::new(x), if (k / 700) % 2 == 0 { 0.5 } else { -0.5 });
            x = 0.98 * x + 0.03 * r.command;
        }
        assert!(learner.engaged());
        let mut image = [0u8; Lag::SNAPSHOT_LEN];
        learner.snapshot(&mut image).unwrap();
        let body_crc = crate::snapshot::crc32(&image[..image.len() - super::CRC_LEN]);
        assert_eq!((body_crc, learner.config_hash()), (0x0e51_42e7, 0x55dc_ca6c));
    }
}
