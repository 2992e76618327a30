//! Persisting what the learner has learned: its gains, the supervisor's state and the probing
//! schedule, in a fixed-size, checked byte image (the evaluation window in progress is not kept:
//! a restored learner starts a new one).
//!
//! Layout (little-endian): magic `b"ADQL"`, format version (u16), scalar tag, sizes N, NR, NI
//! (one byte each), flags (bit 0 engaged, bit 1 engaged with the good gain, bit 2 on trial, bit 3
//! built behind a fallback controller: a restore into the other kind is refused), the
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

use crate::Scalar;
use nalgebra::SMatrix;

use super::QLearner;
use crate::linalg::{all_finite, all_within};
use crate::snapshot::{ConfigHasher, Reader, SnapshotError, SnapshotScalar, Writer, open_image, seal_image};

const MAGIC: [u8; 4] = *b"ADQL";
/// The learner's snapshot format version.
pub const LEARNER_SNAPSHOT_VERSION: u16 = 2;
const HEADER_LEN: usize = 20;
const CRC_LEN: usize = 4;

impl<
    T: Scalar + SnapshotScalar,
    const N: usize,
    const NR: usize,
    const NI: usize,
    const NS: usize,
    const NZ: usize,
    const P: usize,
> QLearner<T, N, NR, NI, NS, NZ, P>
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
        let mut h = ConfigHasher::<T>::new();
        h.byte(T::TAG);
        h.bytes(&Self::sizes());
        h.scalar(c.sample_time);
        h.u32(c.tracked_state as u32);
        h.matrix(&c.state_scale);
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
            h.scalar(v);
        }
        h.hash
    }

    /// Writes the learned state into `out`, which must be exactly [`Self::SNAPSHOT_LEN`] bytes.
    pub fn snapshot(&self, out: &mut [u8]) -> Result<(), SnapshotError> {
        if out.len() != Self::SNAPSHOT_LEN {
            return Err(SnapshotError::WrongLength { expected: Self::SNAPSHOT_LEN, got: out.len() });
        }
        let s = &self.supervisor;
        let mut header = [0u8; HEADER_LEN];
        header[..4].copy_from_slice(&MAGIC);
        header[4..6].copy_from_slice(&LEARNER_SNAPSHOT_VERSION.to_le_bytes());
        header[6] = T::TAG;
        header[7..10].copy_from_slice(&Self::sizes());
        header[10] = u8::from(s.engaged)
            | (u8::from(s.good_engaged) << 1)
            | (u8::from(s.on_trial) << 2)
            | (u8::from(self.behind_fallback) << 3);
        header[12..16].copy_from_slice(&self.config_hash().to_le_bytes());
        header[16..20].copy_from_slice(&self.probe.rng.to_le_bytes());
        let Some((head, rest)) = out.split_at_mut_checked(HEADER_LEN) else {
            return Err(SnapshotError::WrongLength { expected: Self::SNAPSHOT_LEN, got: 0 });
        };
        head.copy_from_slice(&header);
        let mut w = Writer::<T>::new(rest);
        w.matrix(&s.in_force);
        w.matrix(&s.good);
        w.scalar(s.good_cost);
        w.scalar(self.amplitude);
        w.scalar(self.forgetting);
        seal_image(out);
        Ok(())
    }

    /// Restores what [`Self::snapshot`] wrote, after checking length, magic, version, sizes,
    /// scalar type, configuration hash, checksum and the health of every value; on any failure
    /// the learner is untouched. On success it also [restarts](Self::restart).
    pub fn restore(&mut self, image: &[u8]) -> Result<(), SnapshotError> {
        let (header, rest) =
            open_image::<HEADER_LEN>(image, Self::SNAPSHOT_LEN, MAGIC, LEARNER_SNAPSHOT_VERSION)?;
        let hash = u32::from_le_bytes([header[12], header[13], header[14], header[15]]);
        if header[6] != T::TAG || header[7..10] != Self::sizes() || hash != self.config_hash() {
            return Err(SnapshotError::ConfigurationMismatch);
        }
        let flags = header[10];
        if flags & !0b1111 != 0 || header[11] != 0 {
            return Err(SnapshotError::InvalidContents);
        }
        if (flags & 8 != 0) != self.behind_fallback {
            // Learned behind a fallback controller and restored without one, or the reverse.
            return Err(SnapshotError::ConfigurationMismatch);
        }
        let rng = u32::from_le_bytes([header[16], header[17], header[18], header[19]]);
        let mut r = Reader::<T>::new(rest);
        let in_force: SMatrix<T, 1, NS> = r.matrix();
        let good: SMatrix<T, 1, NS> = r.matrix();
        let good_cost = r.scalar();
        let amplitude = r.scalar();
        let forgetting: T = r.scalar();
        let limit = self.config.supervisor.gain_limit;
        let healthy = all_finite(&in_force)
            & all_finite(&good)
            & all_within(&in_force, limit)
            & all_within(&good, limit)
            & (good_cost >= T::zero())
            & good_cost.is_finite()
            & (amplitude >= T::zero())
            & (amplitude <= self.config.probing.amplitude)
            & (rng != 0)
            & (forgetting >= self.derived.forgetting)
            & (forgetting <= self.config.sample_time / self.config.horizon_start);
        // Not on trial: the gain in force is the good one.
        let consistent = (flags & 4 != 0) | ((in_force == good) & ((flags & 1 != 0) == (flags & 2 != 0)));
        let healthy = healthy & consistent;
        if !healthy {
            return Err(SnapshotError::InvalidContents);
        }
        let s = &mut self.supervisor;
        s.in_force = in_force;
        s.good = good;
        s.good_cost = good_cost;
        s.engaged = flags & 1 != 0;
        s.good_engaged = flags & 2 != 0;
        s.on_trial = flags & 4 != 0;
        self.probe.rng = rng;
        self.amplitude = amplitude;
        self.forgetting = forgetting;
        self.restart();
        Ok(())
    }
}
