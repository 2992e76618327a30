//! [`SimFlash`]: a NOR flash in RAM with NOR semantics and a power-cut hook, for host tests and
//! for the QEMU firmware (which has no flash to write).
//!
//! It behaves as NOR flash does, as far as a store can tell:
//!
//! - `erase` sets whole erase units to `0xFF`; `write` takes `WRITE`-aligned offsets and lengths,
//!   and refuses to program a word that is not erased (`SimFlashError::NotErased`), so a store that
//!   writes a word twice between erases fails its tests;
//! - every word written (`WRITE` bytes) and every word erased is one **step**; [`SimFlash::steps`]
//!   counts them, so a test can count the steps of an operation and then
//! - [`SimFlash::cut_power_after`]`(k)`: the first `k` steps complete, step `k + 1` is torn
//!   (see [`Torn`]) and the power stays off: every later operation fails with
//!   `SimFlashError::PowerOff` until [`SimFlash::power_on`]. A torn write leaves its word
//!   partially programmed; a torn erase leaves the words before it erased, its word half erased
//!   and the rest of the unit as it was;
//! - [`SimFlash::set_garbage_reads`] makes every read return pseudo-random bytes (a bad bus or
//!   a dead chip).
//!
//! The pseudo-random numbers (torn words, garbage reads) come from a seeded xorshift generator,
//! so every test repeats exactly.
//!
//! ```
//! use adaptrack_firmware::store::sim_flash::SimFlash;
//! use embedded_storage::nor_flash::{NorFlash, ReadNorFlash};
//!
//! let mut flash = SimFlash::<1024, 4, 256>::new();
//! flash.write(0, &[0x12, 0x34, 0x56, 0x78]).unwrap();
//! assert!(flash.write(0, &[0; 4]).is_err()); // not erased: NOR cannot write a word twice
//! flash.cut_power_after(1);
//! assert!(flash.write(4, &[0; 8]).is_err()); // the second word is torn, then the power is off
//! flash.power_on();
//! let mut word = [0u8; 4];
//! flash.read(0, &mut word).unwrap();
//! assert_eq!(word, [0x12, 0x34, 0x56, 0x78]);
//! flash.erase(0, 256).unwrap();
//! flash.read(0, &mut word).unwrap();
//! assert_eq!(word, [0xFF; 4]);
//! ```

use embedded_storage::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash, check_erase, check_read, check_write,
};

/// What a torn step leaves in its word.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Torn {
    /// What NOR flash does: a torn write clears a random subset of the bits it was clearing
    /// (`old & (new | random)`), a torn erase sets a random subset of the bits
    /// (`old | random`).
    Partial,
    /// Anything at all: the word becomes pseudo-random bytes (the embedded-storage contract only
    /// says "undefined").
    Arbitrary,
}

/// An error of [`SimFlash`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SimFlashError {
    /// Offset or length not aligned to the read, write or erase size.
    NotAligned,
    /// Outside the flash.
    OutOfBounds,
    /// A write to a word that is not erased (all `0xFF`).
    NotErased,
    /// The power was cut ([`SimFlash::cut_power_after`]); nothing works until
    /// [`SimFlash::power_on`].
    PowerOff,
}

impl NorFlashError for SimFlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            Self::NotAligned => NorFlashErrorKind::NotAligned,
            Self::OutOfBounds => NorFlashErrorKind::OutOfBounds,
            Self::NotErased | Self::PowerOff => NorFlashErrorKind::Other,
        }
    }
}

impl From<NorFlashErrorKind> for SimFlashError {
    fn from(kind: NorFlashErrorKind) -> Self {
        match kind {
            NorFlashErrorKind::NotAligned => Self::NotAligned,
            _ => Self::OutOfBounds,
        }
    }
}

/// A simulated NOR flash of `SIZE` bytes, written in words of `WRITE` bytes and erased in units
/// of `ERASE` bytes (see the [module docs](self)). `WRITE` must divide `ERASE` and `ERASE` must
/// divide `SIZE`; [`SimFlash::new`] checks this at compile time.
#[derive(Clone, Debug)]
pub struct SimFlash<const SIZE: usize, const WRITE: usize, const ERASE: usize> {
    data: [u8; SIZE],
    steps: u64,
    /// Steps left before the cut, if one is armed.
    cut_after: Option<u64>,
    powered: bool,
    torn: Torn,
    garbage_reads: bool,
    rng: u32,
}

impl<const SIZE: usize, const WRITE: usize, const ERASE: usize> Default for SimFlash<SIZE, WRITE, ERASE> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const SIZE: usize, const WRITE: usize, const ERASE: usize> SimFlash<SIZE, WRITE, ERASE> {
    const GEOMETRY_OK: () = assert!(
        WRITE > 0
            && ERASE > 0
            && ERASE.is_multiple_of(WRITE)
            && SIZE.is_multiple_of(ERASE)
            && SIZE <= u32::MAX as usize,
        "SimFlash: WRITE must divide ERASE, ERASE must divide SIZE"
    );

    /// An erased flash (every byte `0xFF`), powered, torn words [`Torn::Partial`], seed 1.
    pub const fn new() -> Self {
        let () = Self::GEOMETRY_OK;
        Self {
            data: [0xFF; SIZE],
            steps: 0,
            cut_after: None,
            powered: true,
            torn: Torn::Partial,
            garbage_reads: false,
            rng: 1,
        }
    }

    /// Seeds the generator of torn words and garbage reads (0 is replaced by 1).
    pub fn seed(&mut self, seed: u32) {
        self.rng = if seed == 0 { 1 } else { seed };
    }

    /// Chooses what a torn step leaves behind.
    pub fn set_torn(&mut self, torn: Torn) {
        self.torn = torn;
    }

    /// Lets `k` more steps (word writes, word erases) complete, tears the next one and leaves the
    /// power off.
    pub fn cut_power_after(&mut self, k: u64) {
        self.cut_after = Some(k);
    }

    /// Restores the power (and disarms a cut that has not happened yet): the reboot.
    pub fn power_on(&mut self) {
        self.powered = true;
        self.cut_after = None;
    }

    /// True while the power is on.
    pub fn is_powered(&self) -> bool {
        self.powered
    }

    /// Steps (word writes and word erases) done since creation, the torn one included.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Makes every read return pseudo-random bytes (true) or the contents (false).
    pub fn set_garbage_reads(&mut self, on: bool) {
        self.garbage_reads = on;
    }

    /// The raw contents.
    pub fn contents(&self) -> &[u8; SIZE] {
        &self.data
    }

    /// The raw contents, to corrupt on purpose.
    pub fn contents_mut(&mut self) -> &mut [u8; SIZE] {
        &mut self.data
    }

    /// Fills the whole flash with pseudo-random bytes from the generator.
    pub fn fill_random(&mut self) {
        let mut rng = self.rng;
        self.data.iter_mut().for_each(|b| *b = next_byte(&mut rng));
        self.rng = rng;
    }

    fn random_byte(&mut self) -> u8 {
        next_byte(&mut self.rng)
    }

    /// Accounts for one step; false if it is the torn one (the power goes off).
    fn step(&mut self) -> Result<bool, SimFlashError> {
        if !self.powered {
            return Err(SimFlashError::PowerOff);
        }
        self.steps += 1;
        match self.cut_after {
            Some(0) => {
                self.powered = false;
                self.cut_after = None;
                Ok(false)
            }
            Some(ref mut left) => {
                *left -= 1;
                Ok(true)
            }
            None => Ok(true),
        }
    }
}

/// xorshift32, one byte per step.
fn next_byte(state: &mut u32) -> u8 {
    let mut x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    (x >> 24) as u8
}

impl<const SIZE: usize, const WRITE: usize, const ERASE: usize> ErrorType for SimFlash<SIZE, WRITE, ERASE> {
    type Error = SimFlashError;
}

impl<const SIZE: usize, const WRITE: usize, const ERASE: usize> ReadNorFlash
    for SimFlash<SIZE, WRITE, ERASE>
{
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        if !self.powered {
            return Err(SimFlashError::PowerOff);
        }
        check_read(self, offset, bytes.len())?;
        if self.garbage_reads {
            bytes.iter_mut().for_each(|b| *b = self.random_byte());
            return Ok(());
        }
        let start = offset as usize;
        let src = self.data.get(start..start + bytes.len()).ok_or(SimFlashError::OutOfBounds)?;
        bytes.copy_from_slice(src);
        Ok(())
    }

    fn capacity(&self) -> usize {
        SIZE
    }
}

impl<const SIZE: usize, const WRITE: usize, const ERASE: usize> NorFlash for SimFlash<SIZE, WRITE, ERASE> {
    const WRITE_SIZE: usize = WRITE;
    const ERASE_SIZE: usize = ERASE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        if !self.powered {
            return Err(SimFlashError::PowerOff);
        }
        check_erase(self, from, to)?;
        for word in (from as usize..to as usize).step_by(WRITE) {
            let completes = self.step()?;
            let torn = self.torn;
            for i in word..word + WRITE {
                let old = self.data.get(i).copied().ok_or(SimFlashError::OutOfBounds)?;
                let new = match (completes, torn) {
                    (true, _) => 0xFF,
                    (false, Torn::Partial) => old | self.random_byte(),
                    (false, Torn::Arbitrary) => self.random_byte(),
                };
                if let Some(b) = self.data.get_mut(i) {
                    *b = new;
                }
            }
            if !completes {
                return Err(SimFlashError::PowerOff);
            }
        }
        Ok(())
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        if !self.powered {
            return Err(SimFlashError::PowerOff);
        }
        check_write(self, offset, bytes.len())?;
        for (n, chunk) in bytes.chunks(WRITE).enumerate() {
            let word = offset as usize + n * WRITE;
            let target = self.data.get(word..word + WRITE).ok_or(SimFlashError::OutOfBounds)?;
            if target.iter().any(|b| *b != 0xFF) {
                return Err(SimFlashError::NotErased);
            }
            let completes = self.step()?;
            let torn = self.torn;
            for (i, value) in (word..).zip(chunk) {
                let old = self.data.get(i).copied().ok_or(SimFlashError::OutOfBounds)?;
                let new = match (completes, torn) {
                    (true, _) => old & value,
                    (false, Torn::Partial) => old & (value | self.random_byte()),
                    (false, Torn::Arbitrary) => self.random_byte(),
                };
                if let Some(b) = self.data.get_mut(i) {
                    *b = new;
                }
            }
            if !completes {
                return Err(SimFlashError::PowerOff);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nor_semantics() {
        let mut f = SimFlash::<64, 4, 16>::new();
        assert_eq!(f.write(1, &[0; 4]), Err(SimFlashError::NotAligned));
        assert_eq!(f.write(0, &[0; 3]), Err(SimFlashError::NotAligned));
        assert_eq!(f.write(64, &[0; 4]), Err(SimFlashError::OutOfBounds));
        assert_eq!(f.erase(0, 8), Err(SimFlashError::NotAligned));
        f.write(0, &[0xF0, 0x0F, 0xAA, 0x55]).unwrap();
        assert_eq!(f.write(0, &[0; 4]), Err(SimFlashError::NotErased));
        assert_eq!(&f.contents()[..4], &[0xF0, 0x0F, 0xAA, 0x55]);
        assert_eq!(f.steps(), 1);
        f.erase(0, 16).unwrap();
        assert_eq!(f.steps(), 5, "an erase unit of 16 bytes is 4 word steps");
        assert!(f.contents().iter().all(|b| *b == 0xFF));
    }

    #[test]
    fn a_torn_write_only_clears_bits_it_was_asked_to_clear() {
        for seed in 1..200 {
            let mut f = SimFlash::<16, 4, 16>::new();
            f.seed(seed);
            f.cut_power_after(1);
            let second = [0x5A, 0xC3, 0x00, 0xFE];
            let mut both = [0x0F, 0xF0, 0x00, 0x3C, 0, 0, 0, 0];
            both[4..].copy_from_slice(&second);
            assert_eq!(f.write(0, &both), Err(SimFlashError::PowerOff));
            assert!(!f.is_powered());
            assert_eq!(f.write(8, &[0; 4]), Err(SimFlashError::PowerOff));
            let c = f.contents();
            assert_eq!(&c[..4], &[0x0F, 0xF0, 0x00, 0x3C], "the first word completed");
            // Bits meant to stay 1 stayed 1; the others may or may not have been cleared.
            assert!(c[4..8].iter().zip(&second).all(|(torn, want)| torn & want == *want));
            assert!(c[8..].iter().all(|b| *b == 0xFF), "the rest untouched");
            f.power_on();
            assert!(f.is_powered());
        }
    }

    #[test]
    fn a_torn_erase_leaves_earlier_words_erased_and_later_ones_as_they_were() {
        let mut f = SimFlash::<32, 4, 32>::new();
        f.write(0, &[0u8; 32]).unwrap();
        f.cut_power_after(3);
        assert_eq!(f.erase(0, 32), Err(SimFlashError::PowerOff));
        let c = *f.contents();
        assert!(c[..12].iter().all(|b| *b == 0xFF));
        assert!(c[16..].iter().all(|b| *b == 0));
    }

    #[test]
    fn garbage_reads_and_random_fill_are_seeded() {
        let mut a = SimFlash::<64, 4, 16>::new();
        let mut b = SimFlash::<64, 4, 16>::new();
        a.seed(7);
        b.seed(7);
        a.fill_random();
        b.fill_random();
        assert_eq!(a.contents(), b.contents());
        a.set_garbage_reads(true);
        let mut buf = [0u8; 16];
        a.read(0, &mut buf).unwrap();
        assert_ne!(&buf[..], &a.contents()[..16]);
    }
}
