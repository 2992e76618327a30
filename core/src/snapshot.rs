//! Persisting what the controller has learned: a fixed-size, checked byte image of its state.
//!
//! [`Controller::snapshot`] writes the critics, the actors, the error and command memories and the
//! last transition into a byte array of exactly [`Controller::SNAPSHOT_LEN`] bytes;
//! [`Controller::restore`] checks everything before it touches the controller, so a failed restore
//! leaves it as it was. A round trip is bit-exact: the restored controller continues exactly as the
//! original would have. After a reboot, call [`Controller::restart`] after restoring so that the
//! first tick does not learn from a transition that spans the outage.
//!
//! Layout (little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic `b"ADTK"` |
//! | 4..6 | format version ([`SNAPSHOT_VERSION`]) |
//! | 6 | scalar tag ([`SnapshotScalar::TAG`]) |
//! | 7..11 | sizes N, M, NE, NC (one byte each) |
//! | 11 | flags: bit 0 memory valid, bit 1 transition valid |
//! | 12..16 | consecutive fault ticks (u32) |
//! | 16..20 | FNV-1a hash of the configuration ([`Controller::config_hash`]) |
//! | 20..36 | probing generators: tracker state, tracker ticks, optimizer state, optimizer ticks (u32) |
//! | 36..L-4 | the scalars, in the order of [`Controller::SNAPSHOT_SCALARS`] |
//! | L-4..L | CRC-32 (IEEE, as in zlib) of bytes 0..L-4 |
//!
//! ```
//! use adaptrack::presets::PlantSpec;
//! use adaptrack::{Algorithm, Mode};
//! use nalgebra::SVector;
//!
//! type Two = adaptrack::controller_type!(f32, 2, 1, 3, 0); // two states, one command
//! let plant = PlantSpec::<f32, 2, 1, 3>::unit(0);
//! let config = plant.robust(Mode::TrackerAndOptimizer, Algorithm::Modified);
//! let mut controller = Two::try_new(config).unwrap();
//! controller.tick(&SVector::from([0.5, 0.0]), 1.0);
//!
//! let mut image = [0u8; Two::SNAPSHOT_LEN];
//! controller.snapshot(&mut image).unwrap();
//!
//! let mut rebooted = Two::try_new(config).unwrap();
//! rebooted.restore(&image).unwrap();
//! rebooted.restart(); // after a reboot: keep the weights, forget the stale transition
//! assert_eq!(rebooted.tracker_gain(), controller.tracker_gain());
//!
//! image[30] ^= 1;
//! assert!(rebooted.restore(&image).is_err());
//! ```

use core::fmt;

use crate::Scalar;
use nalgebra::SMatrix;

use crate::config::{ControllerConfig, Mode};
use crate::controller::{Controller, RunState};
use crate::critic::{Algorithm, Regressor};
use crate::learner::{ActorStep, LearningSettings};
use crate::linalg::{all_finite, all_within};
use crate::optimizer::CriticAction;
use crate::probing::{Probe, ProbingConfig};
use crate::safety::LimitedLearning;

/// The snapshot format version this crate writes and reads.
pub const SNAPSHOT_VERSION: u16 = 1;

const MAGIC: [u8; 4] = *b"ADTK";
const HEADER_LEN: usize = 36;
const CRC_LEN: usize = 4;

/// The widest [`SnapshotScalar`] a configuration hash takes (a wider one fails to compile).
pub const MAX_SCALAR_BYTES: usize = 16;

/// A scalar that can be written to and read from a snapshot.
pub trait SnapshotScalar: Copy {
    /// Bytes per value, at most [`MAX_SCALAR_BYTES`].
    const BYTES: usize;
    /// Tag identifying the type in a snapshot.
    const TAG: u8;
    /// Writes the value little-endian into `out[..Self::BYTES]` (nothing if `out` is shorter).
    fn write_le(self, out: &mut [u8]);
    /// Reads a value from `bytes[..Self::BYTES]` (None if `bytes` is shorter).
    fn read_le(bytes: &[u8]) -> Option<Self>;
}

impl SnapshotScalar for f32 {
    const BYTES: usize = 4;
    const TAG: u8 = 1;
    fn write_le(self, out: &mut [u8]) {
        if let Some(dst) = out.get_mut(..4) {
            dst.copy_from_slice(&self.to_le_bytes());
        }
    }
    fn read_le(bytes: &[u8]) -> Option<Self> {
        Some(f32::from_le_bytes(bytes.get(..4)?.try_into().ok()?))
    }
}

impl SnapshotScalar for f64 {
    const BYTES: usize = 8;
    const TAG: u8 = 2;
    fn write_le(self, out: &mut [u8]) {
        if let Some(dst) = out.get_mut(..8) {
            dst.copy_from_slice(&self.to_le_bytes());
        }
    }
    fn read_le(bytes: &[u8]) -> Option<Self> {
        Some(f64::from_le_bytes(bytes.get(..8)?.try_into().ok()?))
    }
}

/// Why a snapshot could not be written or restored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SnapshotError {
    /// The buffer or image is not [`Controller::SNAPSHOT_LEN`] bytes long.
    WrongLength {
        /// The length required.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The image does not start with the snapshot magic number.
    BadMagic,
    /// The image has a format version this crate does not read.
    UnknownVersion(u16),
    /// The image was written by a controller of other sizes, scalar type or configuration.
    ConfigurationMismatch,
    /// The image's checksum does not match its contents (it was corrupted).
    CrcMismatch,
    /// The image is intact but holds weights that fail the health checks (non-finite or beyond
    /// their limits); it was not written by this crate.
    InvalidContents,
}

impl fmt::Display for SnapshotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SnapshotError::WrongLength { expected, got } => {
                write!(f, "snapshot must be {expected} bytes, got {got}")
            }
            SnapshotError::BadMagic => f.write_str("not an adaptrack snapshot (bad magic number)"),
            SnapshotError::UnknownVersion(v) => write!(f, "unknown snapshot format version {v}"),
            SnapshotError::ConfigurationMismatch => {
                f.write_str("snapshot was learned under another configuration, size or scalar type")
            }
            SnapshotError::CrcMismatch => f.write_str("snapshot checksum mismatch (corrupted)"),
            SnapshotError::InvalidContents => {
                f.write_str("snapshot holds non-finite or out-of-limit weights")
            }
        }
    }
}

impl core::error::Error for SnapshotError {}

/// CRC-32 (IEEE 802.3 polynomial, reflected, as zlib's `crc32`), bitwise: no table, the same work
/// for every byte.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for byte in bytes {
        crc ^= u32::from(*byte);
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !crc
}

/// Checks an image of `expected` bytes with an `H`-byte header that starts with `magic` and a
/// little-endian `version`, and ends with the CRC-32 of everything before it: length, magic,
/// version, checksum, in that order. Returns the header and the bytes between it and the CRC.
pub(crate) fn open_image<const H: usize>(
    image: &[u8],
    expected: usize,
    magic: [u8; 4],
    version: u16,
) -> Result<([u8; H], &[u8]), SnapshotError> {
    let wrong = SnapshotError::WrongLength { expected, got: image.len() };
    if image.len() != expected {
        return Err(wrong);
    }
    let Some((header, rest)) = image.split_at_checked(H) else { return Err(wrong) };
    let Ok(header) = <[u8; H]>::try_from(header) else { return Err(wrong) };
    if header.get(..4) != Some(&magic[..]) {
        return Err(SnapshotError::BadMagic);
    }
    let read = header.get(4..6).and_then(|b| b.try_into().ok()).map_or(0, u16::from_le_bytes);
    if read != version {
        return Err(SnapshotError::UnknownVersion(read));
    }
    let body = expected.saturating_sub(CRC_LEN);
    let stored_crc = image.get(body..).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes);
    if stored_crc != Some(crc32(image.get(..body).unwrap_or(&[]))) {
        return Err(SnapshotError::CrcMismatch);
    }
    Ok((header, rest.get(..rest.len().saturating_sub(CRC_LEN)).unwrap_or(&[])))
}

/// Writes the CRC-32 of `out` but its last four bytes into those four bytes.
pub(crate) fn seal_image(out: &mut [u8]) {
    let body = out.len().saturating_sub(CRC_LEN);
    let crc = crc32(out.get(..body).unwrap_or(&[]));
    if let Some(tail) = out.get_mut(body..) {
        tail.copy_from_slice(&crc.to_le_bytes());
    }
}

/// FNV-1a (32-bit) over the configuration's fields, in declaration order.
pub(crate) struct ConfigHasher<T> {
    pub(crate) hash: u32,
    _scalar: core::marker::PhantomData<T>,
}

impl<T: SnapshotScalar> ConfigHasher<T> {
    pub(crate) fn new() -> Self {
        Self { hash: 0x811C_9DC5, _scalar: core::marker::PhantomData }
    }
    pub(crate) fn bytes(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.hash ^= u32::from(*b);
            self.hash = self.hash.wrapping_mul(0x0100_0193);
        }
    }
    pub(crate) fn byte(&mut self, b: u8) {
        self.bytes(&[b]);
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn scalar(&mut self, v: T) {
        // A wider scalar would not fit the buffer and hash nothing: refused at compile time.
        const { assert!(T::BYTES <= MAX_SCALAR_BYTES, "SnapshotScalar::BYTES above MAX_SCALAR_BYTES") };
        let mut buf = [0u8; MAX_SCALAR_BYTES];
        v.write_le(&mut buf);
        self.bytes(buf.get(..T::BYTES).unwrap_or(&[]));
    }
    pub(crate) fn matrix<const R: usize, const C: usize>(&mut self, m: &SMatrix<T, R, C>)
    where
        T: nalgebra::Scalar,
    {
        for v in m.iter() {
            self.scalar(*v);
        }
    }
    fn learning(&mut self, s: &LearningSettings<T>) {
        self.byte(match s.critic.algorithm {
            Algorithm::Direct => 1,
            Algorithm::Modified => 2,
            Algorithm::RecursiveLeastSquares => 3,
        });
        self.byte(match s.critic.regressor {
            Regressor::DifferenceOfBases => 1,
            Regressor::BasisOfDifference => 2,
        });
        self.scalar(s.critic.rate);
        self.byte(u8::from(s.critic.normalized));
        self.scalar(s.critic.discount);
        self.scalar(s.actor_rate);
        self.scalar(s.control_guard);
        self.byte(u8::from(s.reject_guard_failure));
        self.scalar(s.critic_limit);
        self.scalar(s.gain_limit);
        self.scalar(s.critic.rls.forgetting);
        self.scalar(s.critic.rls.initial_covariance);
        self.scalar(s.critic.rls.max_covariance_trace);
        self.byte(match s.actor_step {
            ActorStep::Gradient => 1,
            ActorStep::TowardGreedy => 2,
        });
    }
    fn probing(&mut self, p: &Option<ProbingConfig<T>>) {
        match p {
            Some(p) => {
                self.byte(1);
                self.scalar(p.amplitude);
                self.scalar(p.decay);
                self.u32(p.duration_ticks);
                self.u32(p.seed);
            }
            None => self.byte(0),
        }
    }
}

/// Writes scalars one after another into a byte slice.
pub(crate) struct Writer<'a, T> {
    out: &'a mut [u8],
    at: usize,
    _scalar: core::marker::PhantomData<T>,
}

impl<'a, T: SnapshotScalar + nalgebra::Scalar> Writer<'a, T> {
    pub(crate) fn new(out: &'a mut [u8]) -> Self {
        Self { out, at: 0, _scalar: core::marker::PhantomData }
    }
    pub(crate) fn scalar(&mut self, v: T) {
        if let Some(dst) = self.out.get_mut(self.at..) {
            v.write_le(dst);
        }
        self.at += T::BYTES;
    }
    pub(crate) fn matrix<const R: usize, const C: usize>(&mut self, m: &SMatrix<T, R, C>) {
        for v in m.iter() {
            self.scalar(*v);
        }
    }
}

/// Reads scalars one after another from a byte slice.
pub(crate) struct Reader<'a, T> {
    bytes: &'a [u8],
    at: usize,
    _scalar: core::marker::PhantomData<T>,
}

impl<'a, T: SnapshotScalar + Scalar> Reader<'a, T> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0, _scalar: core::marker::PhantomData }
    }
    pub(crate) fn scalar(&mut self) -> T {
        let v = self.bytes.get(self.at..).and_then(T::read_le).unwrap_or_else(T::zero);
        self.at += T::BYTES;
        v
    }
    pub(crate) fn matrix<const R: usize, const C: usize>(&mut self) -> SMatrix<T, R, C> {
        let mut m = SMatrix::<T, R, C>::zeros();
        for v in m.iter_mut() {
            *v = self.scalar();
        }
        m
    }
}

impl<
    T: Scalar + SnapshotScalar,
    const N: usize,
    const M: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    const WX: usize,
    const WE: usize,
> Controller<T, N, M, D, NE, NC, NS, DE, WX, WE>
{
    /// Number of scalars in a snapshot: tracker critic, gain, covariance, errors, past commands,
    /// last z and cost, probing amplitude; state critic, gain, covariance, last z and cost, probing
    /// amplitude; last command, held command parts, last good measurement and reference.
    pub const SNAPSHOT_SCALARS: usize =
        DE * DE + NS + WE * WE + NE + NC + DE + 2 + D * D + M * N + WX * WX + D + 2 + M + M + 1 + N + 1;

    /// Length of a snapshot in bytes: a 36-byte header, the scalars and a 4-byte CRC (for 5
    /// states, 1 command, 3 errors in f32: 36 + 88 * 4 + 4 = 392 bytes).
    pub const SNAPSHOT_LEN: usize = HEADER_LEN + Self::SNAPSHOT_SCALARS * T::BYTES + CRC_LEN;

    /// The FNV-1a hash of the configuration (sizes, scalar type and every field) that a snapshot
    /// records and a restore requires to match.
    pub fn config_hash(&self) -> u32 {
        hash_config(&self.config)
    }

    /// Writes the learned state into `out`, which must be exactly [`Self::SNAPSHOT_LEN`] bytes.
    pub fn snapshot(&self, out: &mut [u8]) -> Result<(), SnapshotError> {
        if out.len() != Self::SNAPSHOT_LEN {
            return Err(SnapshotError::WrongLength { expected: Self::SNAPSHOT_LEN, got: out.len() });
        }
        let mut header = [0u8; HEADER_LEN];
        header[..4].copy_from_slice(&MAGIC);
        header[4..6].copy_from_slice(&SNAPSHOT_VERSION.to_le_bytes());
        header[6] = T::TAG;
        header[7..11].copy_from_slice(&sizes::<N, M, NE, NC>());
        header[11] = u8::from(self.run.memory_valid) | (u8::from(self.run.transition_valid) << 1);
        header[12..16].copy_from_slice(&self.run.fault_ticks.to_le_bytes());
        header[16..20].copy_from_slice(&self.config_hash().to_le_bytes());
        header[20..24].copy_from_slice(&self.tracker.probe.rng.to_le_bytes());
        header[24..28].copy_from_slice(&self.tracker.probe.ticks.to_le_bytes());
        header[28..32].copy_from_slice(&self.optimizer.probe.rng.to_le_bytes());
        header[32..36].copy_from_slice(&self.optimizer.probe.ticks.to_le_bytes());
        let Some((head, rest)) = out.split_at_mut_checked(HEADER_LEN) else {
            return Err(SnapshotError::WrongLength { expected: Self::SNAPSHOT_LEN, got: 0 });
        };
        head.copy_from_slice(&header);
        let mut w = Writer { out: rest, at: 0, _scalar: core::marker::PhantomData::<T> };
        let t = &self.tracker.pair;
        w.matrix(t.critic().matrix());
        w.matrix(t.actor().gain());
        w.matrix(t.covariance());
        w.matrix(self.tracker.errors());
        w.matrix(self.tracker.past_commands());
        w.matrix(t.last_state_action());
        w.scalar(t.last_cost());
        w.scalar(self.tracker.probe.amplitude);
        let o = &self.optimizer.pair;
        w.matrix(o.critic().matrix());
        w.matrix(o.actor().gain());
        w.matrix(o.covariance());
        w.matrix(o.last_state_action());
        w.scalar(o.last_cost());
        w.scalar(self.optimizer.probe.amplitude);
        w.matrix(&self.run.last_command);
        w.matrix(&self.run.held_optimizer_command);
        w.scalar(self.run.held_tracker_command);
        w.matrix(&self.run.last_measurement);
        w.scalar(self.run.last_reference);
        seal_image(out);
        Ok(())
    }

    /// Restores the state written by [`Self::snapshot`], after checking length, magic number,
    /// version, sizes, scalar type and configuration hash, checksum, and the health of every
    /// weight. On any failure the controller is left untouched.
    pub fn restore(&mut self, image: &[u8]) -> Result<(), SnapshotError> {
        let (header, rest) = open_image::<HEADER_LEN>(image, Self::SNAPSHOT_LEN, MAGIC, SNAPSHOT_VERSION)?;
        let hash = u32::from_le_bytes([header[16], header[17], header[18], header[19]]);
        if header[6] != T::TAG || header[7..11] != sizes::<N, M, NE, NC>() || hash != self.config_hash() {
            return Err(SnapshotError::ConfigurationMismatch);
        }
        let flags = header[11];
        if flags & !0b11 != 0 {
            return Err(SnapshotError::InvalidContents);
        }
        let fault_ticks = u32::from_le_bytes([header[12], header[13], header[14], header[15]]);
        let word =
            |i: usize| header.get(i..i + 4).and_then(|b| b.try_into().ok()).map_or(0, u32::from_le_bytes);
        let (tracker_rng, tracker_probe_ticks) = (word(20), word(24));
        let (optimizer_rng, optimizer_probe_ticks) = (word(28), word(32));

        let mut r = Reader { bytes: rest, at: 0, _scalar: core::marker::PhantomData::<T> };
        let tracker_critic: SMatrix<T, DE, DE> = r.matrix();
        let tracker_gain: SMatrix<T, 1, NS> = r.matrix();
        let tracker_covariance: SMatrix<T, WE, WE> = r.matrix();
        let errors = r.matrix();
        let past_commands = r.matrix();
        let tracker_z = r.matrix();
        let tracker_cost = r.scalar();
        let tracker_amplitude = r.scalar();
        let state_critic: SMatrix<T, D, D> = r.matrix();
        let state_gain: SMatrix<T, M, N> = r.matrix();
        let state_covariance: SMatrix<T, WX, WX> = r.matrix();
        let state_z = r.matrix();
        let state_cost = r.scalar();
        let state_amplitude = r.scalar();
        let run = RunState {
            last_command: r.matrix(),
            held_optimizer_command: r.matrix(),
            held_tracker_command: r.scalar(),
            last_measurement: r.matrix(),
            last_reference: r.scalar(),
            memory_valid: flags & 1 != 0,
            transition_valid: flags & 2 != 0,
            fault_ticks,
        };

        let tl = &self.config.tracker.learning;
        let ol = &self.config.optimizer.learning;
        let healthy = all_finite(&tracker_critic)
            & all_within(&tracker_critic, tl.critic_limit)
            & all_finite(&tracker_gain)
            & all_within(&tracker_gain, tl.gain_limit)
            & all_finite(&state_critic)
            & all_within(&state_critic, ol.critic_limit)
            & all_finite(&state_gain)
            & all_within(&state_gain, ol.gain_limit)
            & all_finite(&tracker_covariance)
            & all_finite(&state_covariance)
            & tracker_amplitude.is_finite()
            & state_amplitude.is_finite()
            & (tracker_rng != 0)
            & (optimizer_rng != 0)
            & all_finite(&errors)
            & all_finite(&past_commands)
            & all_finite(&tracker_z)
            & tracker_cost.is_finite()
            & all_finite(&state_z)
            & state_cost.is_finite()
            & all_finite(&run.last_command)
            & all_finite(&run.held_optimizer_command)
            & run.held_tracker_command.is_finite()
            & all_finite(&run.last_measurement)
            & run.last_reference.is_finite();
        if !healthy {
            return Err(SnapshotError::InvalidContents);
        }

        self.tracker.pair.set_weights(tracker_critic, tracker_gain);
        self.tracker.pair.set_covariance(tracker_covariance);
        self.tracker.pair.set_memory(tracker_z, tracker_cost);
        self.tracker.set_errors(errors);
        self.tracker.set_past_commands(past_commands);
        self.tracker.probe =
            Probe { rng: tracker_rng, amplitude: tracker_amplitude, ticks: tracker_probe_ticks };
        self.optimizer.pair.set_weights(state_critic, state_gain);
        self.optimizer.pair.set_covariance(state_covariance);
        self.optimizer.pair.set_memory(state_z, state_cost);
        self.optimizer.probe =
            Probe { rng: optimizer_rng, amplitude: state_amplitude, ticks: optimizer_probe_ticks };
        self.run = run;
        Ok(())
    }
}

fn sizes<const N: usize, const M: usize, const NE: usize, const NC: usize>() -> [u8; 4] {
    let b = |v: usize| u8::try_from(v).unwrap_or(u8::MAX);
    [b(N), b(M), b(NE), b(NC)]
}

fn hash_config<
    T: Scalar + SnapshotScalar,
    const N: usize,
    const M: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
>(
    c: &ControllerConfig<T, N, M, D, NE, NC, NS, DE>,
) -> u32 {
    let mut h = ConfigHasher::<T>::new();
    h.byte(T::TAG);
    h.bytes(&sizes::<N, M, NE, NC>());
    h.byte(match c.mode {
        Mode::TrackerOnly => 1,
        Mode::TrackerAndOptimizer => 2,
        Mode::OptimizerOnly => 3,
    });
    let t = &c.tracker;
    h.u32(u32::try_from(t.tracked_state).unwrap_or(u32::MAX));
    h.scalar(t.error_scale);
    h.matrix(&t.error_weight);
    h.scalar(t.command_weight);
    h.learning(&t.learning);
    h.matrix(&t.initial_critic);
    h.matrix(&t.initial_gain);
    h.probing(&t.probing);
    let o = &c.optimizer;
    h.matrix(&o.state_weight);
    h.matrix(&o.control_weight);
    h.learning(&o.learning);
    h.byte(match o.critic_action {
        CriticAction::OwnCommand => 1,
        CriticAction::AppliedCommand => 2,
    });
    h.matrix(&o.initial_critic);
    h.matrix(&o.initial_gain);
    h.probing(&o.probing);
    h.matrix(&c.tracker_allocation);
    match &c.actuator.limits {
        Some(range) => {
            h.byte(1);
            h.matrix(&range.lower);
            h.matrix(&range.upper);
        }
        None => h.byte(0),
    }
    match &c.actuator.rate_limit {
        Some(rate) => {
            h.byte(1);
            h.matrix(rate);
        }
        None => h.byte(0),
    }
    h.byte(match c.actuator.limited_learning {
        LimitedLearning::Freeze => 1,
        LimitedLearning::LearnApplied => 2,
    });
    let s = &c.safety;
    h.matrix(&s.measurement_lower);
    h.matrix(&s.measurement_upper);
    h.scalar(s.reference_lower);
    h.scalar(s.reference_upper);
    h.u32(s.hold_ticks);
    h.matrix(&s.neutral_command);
    h.hash
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_plant::{TestController, TestRlsController, rls, robust, step, x0};
    use nalgebra::SVector;

    /// A controller after `ticks` closed-loop ticks on the test plant.
    fn run<C: FnMut(&SVector<f64, 2>, f64) -> f64>(ticks: usize, mut tick: C) -> SVector<f64, 2> {
        let mut x = x0();
        for k in 0..ticks {
            let u = tick(&x, 0.2 * (k as f64 * 1e-2).sin());
            x = step(&x, u);
        }
        x
    }

    fn trained() -> TestController<f64> {
        let mut c = TestController::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        run(300, |x, r| c.tick(x, r).command[0]);
        c
    }

    #[test]
    fn crc32_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn round_trip_is_bit_exact_and_the_restored_controller_continues_identically() {
        let a = trained();
        let mut image = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        a.snapshot(&mut image).unwrap();
        let mut b = TestController::try_new(*a.config()).unwrap();
        b.restore(&image).unwrap();
        let mut again = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        b.snapshot(&mut again).unwrap();
        assert_eq!(image, again);
        let (mut a, mut b) = (a, b);
        let x = SVector::<f64, 2>::from([0.8, -0.1]);
        for k in 0..50 {
            let ra = a.tick(&x, 0.01 * k as f64);
            let rb = b.tick(&x, 0.01 * k as f64);
            assert_eq!(ra, rb);
        }
    }

    #[test]
    fn every_single_bit_flip_is_rejected_and_leaves_the_controller_untouched() {
        let a = trained();
        let mut image = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        a.snapshot(&mut image).unwrap();
        let mut fresh = TestController::try_new(*a.config()).unwrap();
        let mut before = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        fresh.snapshot(&mut before).unwrap();
        for bit in 0..image.len() * 8 {
            let mut bad = image;
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(fresh.restore(&bad).is_err(), "bit {bit} flip accepted");
        }
        let mut after = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        fresh.snapshot(&mut after).unwrap();
        assert_eq!(before, after);
    }

    #[test]
    fn snapshot_from_another_configuration_is_rejected() {
        let a = trained();
        let mut image = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        a.snapshot(&mut image).unwrap();
        let mut other_config = *a.config();
        other_config.tracker.learning.critic.rate = 0.05;
        let mut other = TestController::try_new(other_config).unwrap();
        assert_eq!(other.restore(&image), Err(SnapshotError::ConfigurationMismatch));
        let mut sta = TestController::<f64>::try_new(robust(Mode::TrackerOnly, Algorithm::Modified)).unwrap();
        assert_eq!(sta.restore(&image), Err(SnapshotError::ConfigurationMismatch));
        // Another scalar type has another length.
        let mut f32c =
            TestController::<f32>::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        assert!(matches!(f32c.restore(&image), Err(SnapshotError::WrongLength { .. })));
    }

    #[test]
    fn each_error_is_reported() {
        let a = trained();
        let len = TestController::<f64>::SNAPSHOT_LEN;
        let mut image = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        a.snapshot(&mut image).unwrap();
        let mut c = TestController::try_new(*a.config()).unwrap();
        assert_eq!(
            c.restore(&image[..len - 1]),
            Err(SnapshotError::WrongLength { expected: len, got: len - 1 })
        );
        assert_eq!(a.snapshot(&mut [0u8; 3]), Err(SnapshotError::WrongLength { expected: len, got: 3 }));
        let mut bad = image;
        bad[0] = b'X';
        assert_eq!(c.restore(&bad), Err(SnapshotError::BadMagic));
        let mut bad = image;
        bad[4] = 9;
        assert_eq!(c.restore(&bad), Err(SnapshotError::UnknownVersion(9)));
        let mut bad = image;
        bad[40] ^= 0x10;
        assert_eq!(c.restore(&bad), Err(SnapshotError::CrcMismatch));
        // A well-formed image with a NaN weight (not something this crate writes).
        let mut bad = image;
        bad[HEADER_LEN..HEADER_LEN + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        let crc = crc32(&bad[..len - 4]);
        bad[len - 4..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(c.restore(&bad), Err(SnapshotError::InvalidContents));
    }

    #[test]
    fn rls_controller_round_trips_with_its_covariances_and_probes() {
        let mut a = TestRlsController::<f64>::try_new(rls(Mode::TrackerAndOptimizer)).unwrap();
        let x = run(100, |x, r| a.tick(x, r).command[0]);
        let mut image = [0u8; TestRlsController::<f64>::SNAPSHOT_LEN];
        a.snapshot(&mut image).unwrap();
        let mut b = TestRlsController::<f64>::try_new(*a.config()).unwrap();
        b.restore(&image).unwrap();
        assert_eq!(b.optimizer().actor_critic().covariance(), a.optimizer().actor_critic().covariance());
        for k in 0..50 {
            assert_eq!(a.tick(&x, 0.01 * k as f64), b.tick(&x, 0.01 * k as f64));
        }
    }

    #[test]
    fn the_configuration_hash_covers_every_byte_of_a_scalar() {
        fn hash<T: SnapshotScalar>(v: T) -> u32 {
            let mut h = ConfigHasher::<T>::new();
            h.scalar(v);
            h.hash
        }
        // The lowest and the highest byte of each width.
        assert_ne!(hash(1.0f64), hash(1.0f64 + f64::EPSILON));
        assert_ne!(hash(1.0f64), hash(-1.0f64));
        assert_ne!(hash(1.0f32), hash(1.0f32 + f32::EPSILON));
        assert_ne!(hash(1.0f32), hash(-1.0f32));
        let fix = crate::fixed_point::Fix64::from_f64;
        assert_ne!(hash(fix(1.0)), hash(fix(1.0) + crate::fixed_point::Fix64::DELTA));
        assert_ne!(hash(fix(1.0)), hash(fix(-1.0)));
    }

    #[test]
    fn snapshot_length_by_hand() {
        // Tracker: critic 16, gain 3, covariance 1, errors 3, last z 4, cost and amplitude 2;
        // optimizer: critic 9, gain 2, covariance 1, last z 3, cost and amplitude 2; last command,
        // held parts 2, reference 1, measurement 2.
        assert_eq!(TestController::<f32>::SNAPSHOT_SCALARS, 29 + 17 + 1 + 2 + 1 + 2);
        assert_eq!(TestController::<f32>::SNAPSHOT_LEN, 36 + 52 * 4 + 4);
    }
}
