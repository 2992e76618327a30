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
//! The code states this layout once, as a walk over the fields after the version that hands each
//! value to a visitor: the snapshot's visitor writes it, the restore's reads the image's value in
//! its place and checks it, and the configuration hash walks the configuration's fields with a
//! visitor that hashes them. The learner's snapshot ([`crate::qlqt::snapshot`]) is walked the same
//! way.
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
use core::marker::PhantomData;

use crate::Scalar;

use crate::config::{ControllerConfig, Mode};
use crate::controller::{Controller, RunState};
use crate::critic::{Algorithm, CriticUpdate, GradientSettings, Regressor, RlsSettings, UpdateSettings};
use crate::learner::{ActorCritic, ActorStep, LearningSettings};
use crate::optimizer::{CriticAction, Optimizer};
use crate::probing::ProbingConfig;
use crate::safety::LimitedLearning;
use crate::tracker::Tracker;

/// The snapshot format version this crate writes and reads.
///
/// Version 2: the critic updates are types; a loop that learns by a gradient update stores no
/// covariance (version 1 stored a 1 x 1 placeholder), and the configuration hash covers the
/// settings of each loop's update.
pub const SNAPSHOT_VERSION: u16 = 2;

const MAGIC: [u8; 4] = *b"ADTK";
/// Magic number and format version, the start of every image (the learner's too).
const PREFIX_LEN: usize = 6;
/// The prefix and the header fields of [`Controller::walk_image`], in bytes.
const HEADER_LEN: usize = PREFIX_LEN + 1 + 4 + 1 + 4 + 4 + 16;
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

/// Checks an image of `expected` bytes that starts with `magic` and a little-endian `version`
/// and ends with the CRC-32 of everything before it: length, magic, version, checksum, in that
/// order. Returns the bytes between the version and the CRC, for a [`Reader`].
pub(crate) fn open_image(
    image: &[u8],
    expected: usize,
    magic: [u8; 4],
    version: u16,
) -> Result<&[u8], SnapshotError> {
    if image.len() != expected || expected < PREFIX_LEN + CRC_LEN {
        return Err(SnapshotError::WrongLength { expected, got: image.len() });
    }
    if image.get(..4) != Some(&magic[..]) {
        return Err(SnapshotError::BadMagic);
    }
    let read = image.get(4..PREFIX_LEN).and_then(|b| b.try_into().ok()).map_or(0, u16::from_le_bytes);
    if read != version {
        return Err(SnapshotError::UnknownVersion(read));
    }
    let body = expected - CRC_LEN;
    let stored_crc = image.get(body..).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes);
    if stored_crc != Some(crc32(image.get(..body).unwrap_or(&[]))) {
        return Err(SnapshotError::CrcMismatch);
    }
    Ok(image.get(PREFIX_LEN..body).unwrap_or(&[]))
}

/// Checks that `out` is `expected` bytes long and writes `magic` and `version` at its start.
/// Returns the bytes between the version and the CRC, for a [`Writer`]; [`seal_image`] then
/// writes the CRC.
pub(crate) fn start_image(
    out: &mut [u8],
    expected: usize,
    magic: [u8; 4],
    version: u16,
) -> Result<&mut [u8], SnapshotError> {
    let got = out.len();
    let wrong = SnapshotError::WrongLength { expected, got };
    if got != expected || got < PREFIX_LEN + CRC_LEN {
        return Err(wrong);
    }
    let (prefix, rest) = out.split_at_mut(PREFIX_LEN);
    prefix.get_mut(..4).ok_or(wrong)?.copy_from_slice(&magic);
    prefix.get_mut(4..).ok_or(wrong)?.copy_from_slice(&version.to_le_bytes());
    rest.get_mut(..got - PREFIX_LEN - CRC_LEN).ok_or(wrong)
}

/// Writes the CRC-32 of `out` but its last four bytes into those four bytes.
pub(crate) fn seal_image(out: &mut [u8]) {
    let body = out.len().saturating_sub(CRC_LEN);
    let crc = crc32(out.get(..body).unwrap_or(&[]));
    if let Some(tail) = out.get_mut(body..) {
        tail.copy_from_slice(&crc.to_le_bytes());
    }
}

mod visit {
    //! The walk's visitor and checks, nominally public in this private module: they are reachable
    //! through [`crate::critic::UpdateSettings`], which walks each update's settings.
    use super::{Scalar, SnapshotScalar};
    use nalgebra::SMatrix;

    /// What a restore requires of a value of an image.
    #[derive(Clone, Copy, Debug)]
    pub enum Check<T> {
        /// Finite.
        Finite,
        /// Finite and at most this in magnitude.
        Within(T),
        /// From the first to the second, both included (so not NaN).
        Between(T, T),
    }

    impl<T: Scalar> Check<T> {
        pub(crate) fn passes(self, v: T) -> bool {
            match self {
                Check::Finite => v.is_finite(),
                Check::Within(limit) => v.is_finite() & (v.abs() <= limit),
                Check::Between(low, high) => (v >= low) & (v <= high),
            }
        }
    }

    /// One walk over the fields of an image in their order, after the magic number and the version
    /// (or over a configuration's fields, for its hash): each value goes through the visitor, which
    /// writes it ([`Writer`]), reads the image's value in its place and checks it ([`Reader`]), or
    /// hashes it ([`ConfigHasher`]), and gives back the value to keep. A layout is written once, as
    /// its walk; snapshot, restore and hash cannot disagree on it.
    pub trait ImageVisitor<T: SnapshotScalar + Scalar> {
        /// Bytes the image must hold as they are (scalar tag, sizes, configuration hash; in a
        /// configuration, an enum's or an option's tag): a restore refuses other bytes as written
        /// under another configuration.
        fn fixed(&mut self, bytes: &[u8]);
        /// A byte of flags: a restore refuses bits outside `allowed`.
        fn flags(&mut self, v: u8, allowed: u8) -> u8;
        /// A count or a generator's state: a restore refuses 0 where `nonzero`.
        fn word(&mut self, v: u32, nonzero: bool) -> u32;
        /// A scalar: a restore refuses one that fails `check`.
        fn scalar(&mut self, v: T, check: Check<T>) -> T;
        /// A matrix, entry by entry, column by column.
        fn matrix<const R: usize, const C: usize>(
            &mut self,
            m: &SMatrix<T, R, C>,
            check: Check<T>,
        ) -> SMatrix<T, R, C> {
            m.map(|x| self.scalar(x, check))
        }
        /// A finite scalar.
        fn value(&mut self, v: T) -> T {
            self.scalar(v, Check::Finite)
        }
        /// A matrix of finite entries.
        fn values<const R: usize, const C: usize>(&mut self, m: &SMatrix<T, R, C>) -> SMatrix<T, R, C> {
            self.matrix(m, Check::Finite)
        }
    }
}
pub(crate) use visit::{Check, ImageVisitor};

/// Writes each value walked as its image holds it, to a [`ByteSink`].
pub(crate) struct Writer<S, T> {
    pub(crate) sink: S,
    _scalar: PhantomData<T>,
}

impl<S, T> Writer<S, T> {
    pub(crate) fn new(sink: S) -> Self {
        Self { sink, _scalar: PhantomData }
    }
}

/// Where a [`Writer`] puts the bytes.
pub(crate) trait ByteSink {
    /// Takes the next bytes.
    fn put(&mut self, bytes: &[u8]);
}

impl<T: SnapshotScalar + Scalar, S: ByteSink> ImageVisitor<T> for Writer<S, T> {
    fn fixed(&mut self, bytes: &[u8]) {
        self.sink.put(bytes);
    }
    fn flags(&mut self, v: u8, _allowed: u8) -> u8 {
        self.sink.put(&[v]);
        v
    }
    fn word(&mut self, v: u32, _nonzero: bool) -> u32 {
        self.sink.put(&v.to_le_bytes());
        v
    }
    fn scalar(&mut self, v: T, _check: Check<T>) -> T {
        // A wider scalar would not fit the buffer and write nothing: refused at compile time.
        const { assert!(T::BYTES <= MAX_SCALAR_BYTES, "SnapshotScalar::BYTES above MAX_SCALAR_BYTES") };
        let mut buf = [0u8; MAX_SCALAR_BYTES];
        v.write_le(&mut buf);
        self.sink.put(buf.get(..T::BYTES).unwrap_or(&[]));
        v
    }
}

/// The bytes of an image, filled one after another (nothing past its end).
pub(crate) struct ImageBytes<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl<'a> ImageBytes<'a> {
    pub(crate) fn new(out: &'a mut [u8]) -> Self {
        Self { out, at: 0 }
    }
}

impl ByteSink for ImageBytes<'_> {
    fn put(&mut self, bytes: &[u8]) {
        if let Some(dst) = self.out.get_mut(self.at..self.at + bytes.len()) {
            dst.copy_from_slice(bytes);
        }
        self.at += bytes.len();
    }
}

/// FNV-1a (32-bit) over the bytes.
pub(crate) struct Fnv1a(pub(crate) u32);

impl ByteSink for Fnv1a {
    fn put(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= u32::from(*b);
            self.0 = self.0.wrapping_mul(0x0100_0193);
        }
    }
}

/// Hashes the values walked (a configuration's), each as an image would hold it.
pub(crate) type ConfigHasher<T> = Writer<Fnv1a, T>;

impl<T> ConfigHasher<T> {
    /// FNV-1a's offset basis: the hash of nothing.
    pub(crate) fn hasher() -> Self {
        Self::new(Fnv1a(0x811C_9DC5))
    }
    /// The hash of the values walked so far.
    pub(crate) fn hash(&self) -> u32 {
        self.sink.0
    }
}

/// Reads the values walked one after another from a byte slice, noting every value that fails
/// its check; [`Reader::verdict`] reports the result once the walk is over.
pub(crate) struct Reader<'a, T> {
    bytes: &'a [u8],
    at: usize,
    mismatch: bool,
    invalid: bool,
    _scalar: PhantomData<T>,
}

impl<'a, T> Reader<'a, T> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0, mismatch: false, invalid: false, _scalar: PhantomData }
    }
    fn take<const K: usize>(&mut self) -> Option<[u8; K]> {
        let got = self.bytes.get(self.at..self.at + K).and_then(|b| b.try_into().ok());
        self.at += K;
        self.invalid |= got.is_none();
        got
    }
    /// Notes that the image was written under another configuration.
    pub(crate) fn mismatch(&mut self) {
        self.mismatch = true;
    }
    /// Notes that the image's contents are not what this crate writes.
    pub(crate) fn invalid(&mut self) {
        self.invalid = true;
    }
    /// The walk's result: a configuration mismatch before invalid contents.
    pub(crate) fn verdict(&self) -> Result<(), SnapshotError> {
        if self.mismatch {
            Err(SnapshotError::ConfigurationMismatch)
        } else if self.invalid {
            Err(SnapshotError::InvalidContents)
        } else {
            Ok(())
        }
    }
}

impl<T: SnapshotScalar + Scalar> ImageVisitor<T> for Reader<'_, T> {
    fn fixed(&mut self, bytes: &[u8]) {
        let got = self.bytes.get(self.at..self.at + bytes.len());
        self.at += bytes.len();
        self.mismatch |= got != Some(bytes);
    }
    fn flags(&mut self, _v: u8, allowed: u8) -> u8 {
        let [v] = self.take::<1>().unwrap_or([0]);
        self.invalid |= v & !allowed != 0;
        v
    }
    fn word(&mut self, _v: u32, nonzero: bool) -> u32 {
        let v = self.take::<4>().map_or(0, u32::from_le_bytes);
        self.invalid |= nonzero & (v == 0);
        v
    }
    fn scalar(&mut self, _v: T, check: Check<T>) -> T {
        let v = self.bytes.get(self.at..).and_then(T::read_le);
        self.at += T::BYTES;
        let v = v.unwrap_or_else(|| {
            self.invalid = true;
            T::zero()
        });
        self.invalid |= !check.passes(v);
        v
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
    UX: CriticUpdate,
    UE: CriticUpdate,
> Controller<T, N, M, D, NE, NC, NS, DE, UX, UE>
{
    /// Number of scalars in a snapshot: tracker critic, gain, update state (the covariance of
    /// recursive least squares, nothing for the gradient updates), errors, past commands, last z
    /// and cost, probing amplitude; state critic, gain, update state, last z and cost, probing
    /// amplitude; last command, held command parts, last good measurement and reference.
    pub const SNAPSHOT_SCALARS: usize = DE * DE
        + NS
        + UE::STATE_SCALARS
        + NE
        + NC
        + DE
        + 2
        + D * D
        + M * N
        + UX::STATE_SCALARS
        + D
        + 2
        + M
        + M
        + 1
        + N
        + 1;

    /// Length of a snapshot in bytes: a 36-byte header, the scalars and a 4-byte CRC (for 5
    /// states, 1 command, 3 errors in f32: 36 + 86 * 4 + 4 = 384 bytes).
    pub const SNAPSHOT_LEN: usize = HEADER_LEN + Self::SNAPSHOT_SCALARS * T::BYTES + CRC_LEN;

    /// The FNV-1a hash of the configuration (sizes, scalar type and every field) that a snapshot
    /// records and a restore requires to match.
    pub fn config_hash(&self) -> u32 {
        let mut h = ConfigHasher::<T>::hasher();
        walk_config(&self.config, &mut h);
        h.hash()
    }

    /// The layout of the [module docs](self) after the version: every value of the image in its
    /// order, through `v`, applied to copies of the parts of the controller that a snapshot
    /// holds, which it returns (a restore commits them once every check has passed).
    fn walk_image(
        &self,
        v: &mut impl ImageVisitor<T>,
    ) -> (Tracker<T, NE, NC, NS, DE, UE>, Optimizer<T, N, M, D, UX>, RunState<T, N, M>) {
        let (mut tracker, mut optimizer, mut run) = (self.tracker, self.optimizer, self.run);
        v.fixed(&[T::TAG]);
        v.fixed(&sizes::<N, M, NE, NC>());
        let flags = v.flags(u8::from(run.memory_valid) | (u8::from(run.transition_valid) << 1), 0b11);
        (run.memory_valid, run.transition_valid) = (flags & 1 != 0, flags & 2 != 0);
        run.safe.fault_ticks = v.word(run.safe.fault_ticks, false);
        v.fixed(&self.config_hash().to_le_bytes());
        for probe in [&mut tracker.probe, &mut optimizer.probe] {
            probe.rng = v.word(probe.rng, true);
            probe.ticks = v.word(probe.ticks, false);
        }
        tracker.pair.walk_weights(&self.config.tracker.learning, v);
        tracker.set_errors(v.values(tracker.errors()));
        tracker.set_past_commands(v.values(tracker.past_commands()));
        tracker.pair.walk_memory(v);
        tracker.probe.amplitude = v.value(tracker.probe.amplitude);
        optimizer.pair.walk_weights(&self.config.optimizer.learning, v);
        optimizer.pair.walk_memory(v);
        optimizer.probe.amplitude = v.value(optimizer.probe.amplitude);
        run.safe.last_command = v.values(&run.safe.last_command);
        run.safe.held.optimizer = v.values(&run.safe.held.optimizer);
        run.safe.held.tracker = v.value(run.safe.held.tracker);
        run.last_measurement = v.values(&run.last_measurement);
        run.last_reference = v.value(run.last_reference);
        (tracker, optimizer, run)
    }

    /// Writes the learned state into `out`, which must be exactly [`Self::SNAPSHOT_LEN`] bytes.
    pub fn snapshot(&self, out: &mut [u8]) -> Result<(), SnapshotError> {
        let body = start_image(out, Self::SNAPSHOT_LEN, MAGIC, SNAPSHOT_VERSION)?;
        self.walk_image(&mut Writer::new(ImageBytes::new(body)));
        seal_image(out);
        Ok(())
    }

    /// Restores the state written by [`Self::snapshot`], after checking length, magic number,
    /// version, sizes, scalar type and configuration hash, checksum, and the health of every
    /// weight. On any failure the controller is left untouched.
    pub fn restore(&mut self, image: &[u8]) -> Result<(), SnapshotError> {
        let mut reader = Reader::new(open_image(image, Self::SNAPSHOT_LEN, MAGIC, SNAPSHOT_VERSION)?);
        let (tracker, optimizer, run) = self.walk_image(&mut reader);
        reader.verdict()?;
        (self.tracker, self.optimizer, self.run) = (tracker, optimizer, run);
        Ok(())
    }
}

impl<T: Scalar + SnapshotScalar, const S: usize, const M: usize, const D: usize, U: CriticUpdate>
    ActorCritic<T, S, M, D, U>
{
    /// The loop's critic (within its limit), actor gain (within its limit) and its update's state
    /// (the covariance of recursive least squares; nothing for the gradient updates).
    fn walk_weights<C>(&mut self, learning: &LearningSettings<T, C>, v: &mut impl ImageVisitor<T>) {
        let critic = v.matrix(self.critic().matrix(), Check::Within(learning.critic_limit));
        let gain = v.matrix(self.actor().gain(), Check::Within(learning.gain_limit));
        self.set_weights(critic, gain);
        let old = U::scalars(self.update_state());
        let mut at = 0;
        let state = U::from_scalars(|| {
            let x = old.get(at).copied().unwrap_or_else(T::zero);
            at += 1;
            v.value(x)
        });
        self.set_update_state(state);
    }

    /// The loop's remembered state-action vector and cost.
    fn walk_memory(&mut self, v: &mut impl ImageVisitor<T>) {
        let z = v.values(self.last_state_action());
        let cost = v.value(self.last_cost());
        self.set_memory(z, cost);
    }
}

fn sizes<const N: usize, const M: usize, const NE: usize, const NC: usize>() -> [u8; 4] {
    let b = |v: usize| u8::try_from(v).unwrap_or(u8::MAX);
    [b(N), b(M), b(NE), b(NC)]
}

/// An option's tag, then its contents.
fn walk_option<T: Scalar + SnapshotScalar, X, V: ImageVisitor<T>>(
    x: &Option<X>,
    v: &mut V,
    walk: impl FnOnce(&X, &mut V),
) {
    match x {
        Some(x) => {
            v.fixed(&[1]);
            walk(x, v);
        }
        None => v.fixed(&[0]),
    }
}

/// The fields of a configuration, in declaration order, after the scalar tag and the sizes.
fn walk_config<
    T: Scalar + SnapshotScalar,
    const N: usize,
    const M: usize,
    const D: usize,
    const NE: usize,
    const NC: usize,
    const NS: usize,
    const DE: usize,
    CX: UpdateSettings<T>,
    CE: UpdateSettings<T>,
>(
    c: &ControllerConfig<T, N, M, D, NE, NC, NS, DE, CX, CE>,
    v: &mut impl ImageVisitor<T>,
) {
    v.fixed(&[T::TAG]);
    v.fixed(&sizes::<N, M, NE, NC>());
    v.fixed(&[match c.mode {
        Mode::TrackerOnly => 1,
        Mode::TrackerAndOptimizer => 2,
        Mode::OptimizerOnly => 3,
    }]);
    let t = &c.tracker;
    v.word(u32::try_from(t.tracked_state).unwrap_or(u32::MAX), false);
    v.value(t.error_scale);
    v.values(&t.error_weight);
    v.value(t.command_weight);
    walk_learning(&t.learning, v);
    v.values(&t.initial_critic);
    v.values(&t.initial_gain);
    walk_option(&t.probing, v, walk_probing);
    let o = &c.optimizer;
    v.values(&o.state_weight);
    v.values(&o.control_weight);
    walk_learning(&o.learning, v);
    v.fixed(&[match o.critic_action {
        CriticAction::OwnCommand => 1,
        CriticAction::AppliedCommand => 2,
    }]);
    v.values(&o.initial_critic);
    v.values(&o.initial_gain);
    walk_option(&o.probing, v, walk_probing);
    v.values(&c.tracker_allocation);
    walk_option(&c.actuator.limits, v, |range, v| {
        v.values(&range.lower);
        v.values(&range.upper);
    });
    walk_option(&c.actuator.rate_limit, v, |rate, v| {
        v.values(rate);
    });
    v.fixed(&[match c.actuator.limited_learning {
        LimitedLearning::Freeze => 1,
        LimitedLearning::LearnApplied => 2,
    }]);
    let s = &c.safety;
    v.values(&s.measurement_lower);
    v.values(&s.measurement_upper);
    v.value(s.reference_lower);
    v.value(s.reference_upper);
    v.word(s.hold_ticks, false);
    v.values(&s.neutral_command);
}

/// A loop's learning settings: its update's ([`UpdateSettings`]), then the actor's and the guards.
fn walk_learning<T: Scalar + SnapshotScalar, C: UpdateSettings<T>>(
    s: &LearningSettings<T, C>,
    v: &mut impl ImageVisitor<T>,
) {
    s.critic.walk(v);
    v.value(s.actor_rate);
    v.value(s.control_guard);
    v.fixed(&[u8::from(s.reject_guard_failure)]);
    v.value(s.critic_limit);
    v.value(s.gain_limit);
    v.fixed(&[match s.actor_step {
        ActorStep::Gradient => 1,
        ActorStep::TowardGreedy => 2,
    }]);
}

/// The settings of a gradient update: algorithm (1, 2), regressor, rate, normalisation, discount.
pub(crate) fn walk_gradient<T: Scalar + SnapshotScalar>(
    s: &GradientSettings<T>,
    v: &mut impl ImageVisitor<T>,
) {
    v.fixed(&[match s.algorithm {
        Algorithm::Direct => 1,
        Algorithm::Modified => 2,
    }]);
    v.fixed(&[match s.regressor {
        Regressor::DifferenceOfBases => 1,
        Regressor::BasisOfDifference => 2,
    }]);
    v.value(s.rate);
    v.fixed(&[u8::from(s.normalized)]);
    v.value(s.discount);
}

/// The settings of recursive least squares: tag 3, discount, forgetting, p0, trace bound.
pub(crate) fn walk_rls<T: Scalar + SnapshotScalar>(s: &RlsSettings<T>, v: &mut impl ImageVisitor<T>) {
    v.fixed(&[3]);
    v.value(s.discount);
    v.value(s.forgetting);
    v.value(s.initial_covariance);
    v.value(s.max_covariance_trace);
}

fn walk_probing<T: Scalar + SnapshotScalar>(p: &ProbingConfig<T>, v: &mut impl ImageVisitor<T>) {
    v.value(p.amplitude);
    v.value(p.decay);
    v.word(p.duration_ticks, false);
    v.word(p.seed, false);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Status;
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
        assert_eq!(b.optimizer().actor_critic().update_state(), a.optimizer().actor_critic().update_state());
        assert_eq!(b.tracker().actor_critic().update_state(), a.tracker().actor_critic().update_state());
        for k in 0..50 {
            assert_eq!(a.tick(&x, 0.01 * k as f64), b.tick(&x, 0.01 * k as f64));
        }
    }

    #[test]
    fn the_configuration_hash_covers_every_byte_of_a_scalar() {
        fn hash<T: SnapshotScalar + Scalar>(v: T) -> u32 {
            let mut h = ConfigHasher::<T>::hasher();
            h.value(v);
            h.hash()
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

    /// The image and the configuration hash of a trained controller, as format version 2 writes
    /// them (its checksums): the format does not move by a bit without a new version. (Version 1's
    /// were 0xe3f2_2e15, 0x3347_82cb and 0x531c_8672, 0x83fa_2890.)
    #[test]
    fn the_image_and_the_hash_are_those_of_format_version_2() {
        let a = trained();
        let mut image = [0u8; TestController::<f64>::SNAPSHOT_LEN];
        a.snapshot(&mut image).unwrap();
        let mut r = TestRlsController::<f32>::try_new(rls(Mode::TrackerAndOptimizer).cast()).unwrap();
        run(100, |x, k| f64::from(r.tick(&x.map(|v| v as f32), k as f32).command[0]));
        let mut rls_image = [0u8; TestRlsController::<f32>::SNAPSHOT_LEN];
        r.snapshot(&mut rls_image).unwrap();
        let body_crc = |image: &[u8]| crc32(&image[..image.len() - CRC_LEN]);
        assert_eq!(SNAPSHOT_VERSION, 2);
        assert_eq!((body_crc(&image), a.config_hash()), (0xaa34_5cb7, 0x5601_aa73));
        assert_eq!((body_crc(&rls_image), r.config_hash()), (0xcdc2_f6c3, 0x0b54_5c92));
    }

    /// The walk fills the image exactly: the header and the scalar count of the layout table
    /// and of [`Controller::SNAPSHOT_SCALARS`] are those of the walk.
    #[test]
    fn the_walk_covers_the_image_exactly() {
        fn walked<const L: usize, C>(walk: impl FnOnce(&mut Writer<ImageBytes<'_>, f32>) -> C) -> usize {
            let mut body = [0u8; L];
            let mut w = Writer::new(ImageBytes::new(&mut body));
            walk(&mut w);
            w.sink.at
        }
        let c =
            TestController::<f32>::try_new(robust(Mode::TrackerAndOptimizer, Algorithm::Modified)).unwrap();
        const LEN: usize = TestController::<f32>::SNAPSHOT_LEN;
        assert_eq!(walked::<LEN, _>(|w| c.walk_image(w)), LEN - PREFIX_LEN - CRC_LEN);
        let r = TestRlsController::<f32>::try_new(rls(Mode::TrackerAndOptimizer).cast()).unwrap();
        const RLS_LEN: usize = TestRlsController::<f32>::SNAPSHOT_LEN;
        assert_eq!(walked::<RLS_LEN, _>(|w| r.walk_image(w)), RLS_LEN - PREFIX_LEN - CRC_LEN);
        assert_eq!(HEADER_LEN, 36);
    }

    #[test]
    fn a_reader_refuses_what_fails_its_check_and_a_mismatch_comes_first() {
        let bytes = [2.0f32.to_le_bytes(), f32::NAN.to_le_bytes(), 0u32.to_le_bytes()].concat();
        let mut r = Reader::<f32>::new(&bytes);
        assert_eq!(r.scalar(0.0, Check::Within(2.0)), 2.0);
        assert_eq!(r.verdict(), Ok(()));
        assert!(r.scalar(0.0, Check::Between(-1.0, 1.0)).is_nan());
        assert_eq!(r.verdict(), Err(SnapshotError::InvalidContents));
        r.fixed(&[1, 0, 0, 0]);
        assert_eq!(r.verdict(), Err(SnapshotError::ConfigurationMismatch));
        // Past the end: nothing read, the contents are invalid.
        let mut short = Reader::<f32>::new(&bytes[..2]);
        assert_eq!(short.word(7, false), 0);
        assert_eq!(short.verdict(), Err(SnapshotError::InvalidContents));
        let checks = [(Check::Within(1.0), 1.5f32, false), (Check::Within(1.0), -1.0, true)];
        let between =
            [(Check::Between(0.0, 1.0), 0.0, true), (Check::Between(0.0, 1.0), f32::INFINITY, false)];
        for (check, v, passes) in checks.into_iter().chain(between) {
            assert_eq!(check.passes(v), passes, "{check:?} {v}");
        }
    }

    const LEN: usize = TestController::<f64>::SNAPSHOT_LEN;

    /// The image of `c`.
    fn image_of(c: &TestController<f64>) -> [u8; LEN] {
        let mut image = [0u8; LEN];
        c.snapshot(&mut image).unwrap();
        image
    }

    /// `image` changed by `edit`, with its CRC recomputed: an image that passes the checksum and
    /// so reaches the checks of the contents.
    fn resealed(image: &[u8; LEN], edit: impl FnOnce(&mut [u8; LEN])) -> [u8; LEN] {
        let mut out = *image;
        edit(&mut out);
        seal_image(&mut out);
        out
    }

    /// Writes `v` as the image's scalar number `index` (from 0, in the order of the walk).
    fn put_scalar(image: &mut [u8], index: usize, v: f64) {
        image[HEADER_LEN + 8 * index..HEADER_LEN + 8 * index + 8].copy_from_slice(&v.to_le_bytes());
    }

    /// Restoring `image` into a copy of `fresh` fails with `error` and leaves the copy as it was.
    fn refused(fresh: &TestController<f64>, image: &[u8; LEN], error: SnapshotError, what: &str) {
        let mut c = TestController::try_new(*fresh.config()).unwrap();
        c.restore(&image_of(fresh)).unwrap();
        assert_eq!(c.restore(image), Err(error), "{what}");
        assert_eq!(image_of(&c), image_of(fresh), "{what}: the controller changed");
    }

    #[test]
    fn every_fixed_header_field_is_checked_behind_a_valid_crc() {
        let a = trained();
        let image = image_of(&a);
        let fresh = TestController::try_new(*a.config()).unwrap();
        assert_eq!(resealed(&image, |_| ()), image);
        // Scalar tag (6), sizes N, M, NE, NC (7..11), configuration hash (16..20): each byte
        // written under another configuration is a mismatch.
        for at in (6..11).chain(16..20) {
            let bad = resealed(&image, |i| i[at] ^= 0x01);
            refused(&fresh, &bad, SnapshotError::ConfigurationMismatch, &format!("byte {at}"));
        }
    }

    #[test]
    fn an_undefined_flag_bit_is_refused_behind_a_valid_crc() {
        let a = trained();
        let image = image_of(&a);
        let fresh = TestController::try_new(*a.config()).unwrap();
        for bit in 2..8 {
            for valid in 0..4u8 {
                let bad = resealed(&image, |i| i[11] = valid | 1 << bit);
                refused(&fresh, &bad, SnapshotError::InvalidContents, &format!("flags {:#04x}", bad[11]));
            }
        }
    }

    #[test]
    fn the_validity_flags_are_written_and_restored_as_they_were() {
        let a = trained();
        for flags in 0..4u8 {
            let (memory_valid, transition_valid) = (flags & 1 != 0, flags & 2 != 0);
            let mut source = TestController::try_new(*a.config()).unwrap();
            source.restore(&image_of(&a)).unwrap();
            (source.run.memory_valid, source.run.transition_valid) = (memory_valid, transition_valid);
            let image = image_of(&source);
            assert_eq!(image[11], flags, "memory {memory_valid}, transition {transition_valid}");
            let mut b = TestController::try_new(*a.config()).unwrap();
            b.restore(&image).unwrap();
            assert_eq!((b.run.memory_valid, b.run.transition_valid), (memory_valid, transition_valid));
            // The first tick after the restore learns from the stored transition only if it was
            // valid.
            let report = b.tick(&SVector::from([0.1, 0.0]), 0.0);
            assert_eq!(report.status.contains(Status::LEARNING_SKIPPED), !transition_valid, "flags {flags}");
        }
    }

    #[test]
    fn a_zero_generator_state_is_refused_and_a_count_is_taken_as_written() {
        let a = trained();
        let image = image_of(&a);
        let fresh = TestController::try_new(*a.config()).unwrap();
        // The tracker's and the optimizer's generator states (20..24, 28..32): a xorshift state
        // of 0 would stay 0.
        for at in [20, 28] {
            let bad = resealed(&image, |i| i[at..at + 4].fill(0));
            refused(&fresh, &bad, SnapshotError::InvalidContents, &format!("generator at {at}"));
        }
        // Counts (fault ticks 12..16, probing ticks 24..28, 32..36) may take any value.
        let counts = resealed(&image, |i| {
            i[12..16].copy_from_slice(&7u32.to_le_bytes());
            i[24..28].copy_from_slice(&0u32.to_le_bytes());
            i[32..36].copy_from_slice(&u32::MAX.to_le_bytes());
        });
        let mut b = TestController::try_new(*a.config()).unwrap();
        b.restore(&counts).unwrap();
        assert_eq!(
            (b.run.safe.fault_ticks, b.tracker.probe.ticks, b.optimizer.probe.ticks),
            (7, 0, u32::MAX)
        );
    }

    #[test]
    fn each_weight_within_its_limit_is_restored_and_beyond_it_refused() {
        let a = trained();
        let image = image_of(&a);
        let fresh = TestController::try_new(*a.config()).unwrap();
        let (tracker, optimizer) = (&a.config().tracker.learning, &a.config().optimizer.learning);
        // The first entries of the tracker critic (scalar 0), the tracker gain (16), the
        // optimizer critic (28) and the optimizer gain (37), with their limits.
        let weights = [
            (0, tracker.critic_limit),
            (16, tracker.gain_limit),
            (28, optimizer.critic_limit),
            (37, optimizer.gain_limit),
        ];
        for (index, limit) in weights {
            for at_limit in [limit, -limit] {
                let ok = resealed(&image, |i| put_scalar(i, index, at_limit));
                let mut b = TestController::try_new(*a.config()).unwrap();
                assert_eq!(b.restore(&ok), Ok(()), "scalar {index} = {at_limit}");
            }
            for beyond in [limit * 1.5, -limit * 1.5, f64::INFINITY, f64::NAN] {
                let bad = resealed(&image, |i| put_scalar(i, index, beyond));
                refused(&fresh, &bad, SnapshotError::InvalidContents, &format!("scalar {index} = {beyond}"));
            }
        }
        // Every other scalar (memories, amplitudes, the latch, the last inputs) must be finite.
        for index in (19..28).chain(39..TestController::<f64>::SNAPSHOT_SCALARS) {
            let bad = resealed(&image, |i| put_scalar(i, index, f64::INFINITY));
            refused(&fresh, &bad, SnapshotError::InvalidContents, &format!("scalar {index}"));
        }
    }

    #[test]
    fn an_image_of_another_length_is_refused_and_no_buffer_but_the_exact_one_is_written() {
        let a = trained();
        let image = image_of(&a);
        let mut c = TestController::try_new(*a.config()).unwrap();
        let mut longer = [0u8; LEN + 1];
        longer[..LEN].copy_from_slice(&image);
        assert_eq!(c.restore(&longer), Err(SnapshotError::WrongLength { expected: LEN, got: LEN + 1 }));
        for got in [0, 9, 10, LEN - 1, LEN + 1, 2 * LEN] {
            let mut out = [0xEEu8; 2 * LEN];
            assert_eq!(a.snapshot(&mut out[..got]), Err(SnapshotError::WrongLength { expected: LEN, got }));
            assert!(out.iter().all(|b| *b == 0xEE), "a buffer of {got} bytes was written");
        }
    }

    #[test]
    fn the_smallest_image_is_a_prefix_and_a_crc_and_a_shorter_one_is_refused() {
        const MAGIC: [u8; 4] = *b"TEST";
        // 10 bytes: magic, version 7, the CRC; nothing between.
        let mut image = [0u8; 10];
        assert_eq!(start_image(&mut image, 10, MAGIC, 7).map(|body| body.len()), Ok(0));
        seal_image(&mut image);
        assert_eq!(image[..6], *b"TEST\x07\x00");
        assert_eq!(image[6..], crc32(b"TEST\x07\x00").to_le_bytes());
        assert_eq!(open_image(&image, 10, MAGIC, 7), Ok(&[][..]));
        // 11 bytes: one byte of body, as written.
        let mut image = [0u8; 11];
        start_image(&mut image, 11, MAGIC, 7).unwrap()[0] = 0x42;
        seal_image(&mut image);
        assert_eq!(open_image(&image, 11, MAGIC, 7), Ok(&[0x42][..]));
        // Fewer than 10 bytes cannot hold the prefix and the CRC, whatever they contain.
        for expected in [0, 3, 4, 6, 9] {
            let mut short = [0u8; 9];
            short[..4].copy_from_slice(&MAGIC);
            short[4] = 7;
            let wrong = SnapshotError::WrongLength { expected, got: expected };
            assert_eq!(open_image(&short[..expected], expected, MAGIC, 7), Err(wrong), "{expected}");
            assert_eq!(start_image(&mut short[..expected], expected, MAGIC, 7), Err(wrong), "{expected}");
        }
    }

    #[test]
    fn a_reader_reports_a_mismatch_or_invalid_contents_noted_from_outside_the_walk() {
        let mut r = Reader::<f64>::new(&[]);
        assert_eq!(r.verdict(), Ok(()));
        r.invalid();
        assert_eq!(r.verdict(), Err(SnapshotError::InvalidContents));
        r.mismatch();
        assert_eq!(r.verdict(), Err(SnapshotError::ConfigurationMismatch));
        let mut r = Reader::<f64>::new(&[]);
        r.mismatch();
        assert_eq!(r.verdict(), Err(SnapshotError::ConfigurationMismatch));
    }

    #[test]
    fn a_learner_restored_behind_a_fallback_or_without_one_must_have_been_learned_so() {
        type Lag = crate::learner_type!(f64, 1, 1, 0);
        let config = crate::qlqt::LearnerConfig::<f64, 1, 1, 0>::builder(0.01, 0).build().unwrap();
        let alone = Lag::try_new(config).unwrap();
        let behind = Lag::try_new_behind_fallback(config).unwrap();
        let (mut alone_image, mut behind_image) = ([0u8; Lag::SNAPSHOT_LEN], [0u8; Lag::SNAPSHOT_LEN]);
        alone.snapshot(&mut alone_image).unwrap();
        behind.snapshot(&mut behind_image).unwrap();
        let mismatch = Err(SnapshotError::ConfigurationMismatch);
        assert_eq!(Lag::try_new(config).unwrap().restore(&behind_image), mismatch);
        assert_eq!(Lag::try_new_behind_fallback(config).unwrap().restore(&alone_image), mismatch);
        assert_eq!(Lag::try_new(config).unwrap().restore(&alone_image), Ok(()));
        assert_eq!(Lag::try_new_behind_fallback(config).unwrap().restore(&behind_image), Ok(()));
    }

    #[test]
    fn each_error_says_what_went_wrong() {
        let cases = [
            (SnapshotError::WrongLength { expected: 384, got: 3 }, "snapshot must be 384 bytes, got 3"),
            (SnapshotError::BadMagic, "not an adaptrack snapshot (bad magic number)"),
            (SnapshotError::UnknownVersion(9), "unknown snapshot format version 9"),
            (
                SnapshotError::ConfigurationMismatch,
                "snapshot was learned under another configuration, size or scalar type",
            ),
            (SnapshotError::CrcMismatch, "snapshot checksum mismatch (corrupted)"),
            (SnapshotError::InvalidContents, "snapshot holds non-finite or out-of-limit weights"),
        ];
        for (error, text) in cases {
            assert_eq!(error.to_string(), text);
        }
    }

    #[test]
    fn each_check_bounds_a_value_on_both_sides_and_refuses_what_is_not_finite() {
        let within = Check::Within(1.0f64);
        for (v, passes) in
            [(1.0, true), (-1.0, true), (0.0, true), (1.5, false), (-1.5, false), (f64::NAN, false)]
        {
            assert_eq!(within.passes(v), passes, "within 1: {v}");
        }
        // Finite even where the limit is not.
        let unlimited = Check::Within(f64::INFINITY);
        assert!(
            unlimited.passes(f64::MAX)
                & !unlimited.passes(f64::INFINITY)
                & !unlimited.passes(f64::NEG_INFINITY)
        );
        let between = Check::Between(0.0f64, 1.0);
        for (v, passes) in
            [(0.0, true), (1.0, true), (0.5, true), (-0.5, false), (1.5, false), (f64::NAN, false)]
        {
            assert_eq!(between.passes(v), passes, "between 0 and 1: {v}");
        }
        for (v, passes) in
            [(f64::MAX, true), (f64::INFINITY, false), (f64::NEG_INFINITY, false), (f64::NAN, false)]
        {
            assert_eq!(Check::Finite.passes(v), passes, "finite: {v}");
        }
    }

    #[test]
    fn snapshot_length_by_hand() {
        // Tracker: critic 16, gain 3, errors 3, last z 4, cost and amplitude 2; optimizer: critic
        // 9, gain 2, last z 3, cost and amplitude 2; last command, held parts 2, reference 1,
        // measurement 2 (no covariance: both loops learn by a gradient update).
        assert_eq!(TestController::<f32>::SNAPSHOT_SCALARS, 28 + 16 + 1 + 2 + 1 + 2);
        assert_eq!(TestController::<f32>::SNAPSHOT_LEN, 36 + 50 * 4 + 4);
        // Recursive least squares stores the covariances: the tracker (state [e_k, e_{k-1},
        // C_{k-1}]) critic 16, gain 3, covariance 10 x 10, errors 2, past command 1, last z 4, cost
        // and amplitude 2; the optimizer 9, 2, covariance 6 x 6, 3, 2; the same 6 of the run.
        assert_eq!(TestRlsController::<f32>::SNAPSHOT_SCALARS, 128 + 52 + 6);
    }
}
