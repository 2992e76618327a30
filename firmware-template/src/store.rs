//! Persisting learned weights across resets and power loss.
//!
//! - [`WeightStore`]: the trait, in the embedded-hal error style (`ErrorType` and
//!   `Error::kind()`): `save` an image, `load` the last one.
//! - [`flash::FlashStore`]: the store for real flash, on any embedded-storage `NorFlash`: a log
//!   of records (sequence number, length, CRC-32, commit word written last) over a ring of at
//!   least two pages, so that the newest valid record wins and a save cut short by a power loss
//!   is skipped. [`flash::FlashRegion`] confines it to part of a chip.
//! - [`sim_flash::SimFlash`]: a NOR flash in RAM with NOR semantics and a power-cut hook; the
//!   power-loss tests run on it, and the QEMU firmware keeps its weights in one (so the template
//!   runs the same store code as a board).
//! - [`gate::SaveGate`]: which snapshots to keep (only weights the learner accepted: no fault,
//!   rejection or guard for the last second) and how often.
//! - [`RamStore`]: the simplest store, an image in RAM.
//!
//! The images are `adaptrack` snapshots (`Controller::snapshot`): fixed length, with a magic
//! number, version, configuration hash and CRC-32 of their own; restore rejects anything stale
//! (another configuration) or corrupted and leaves the controller as it was. The stores add their
//! own framing so that they can tell a complete record from a torn one without knowing the
//! format.
//!
//! ```
//! use adaptrack_firmware::store::{RamStore, WeightStore};
//! let mut store = RamStore::<64>::new();
//! let mut buf = [0u8; 4];
//! assert_eq!(store.load(&mut buf), Ok(None));
//! store.save(&[1, 2, 3, 4]).unwrap();
//! assert_eq!(store.load(&mut buf), Ok(Some(4)));
//! assert_eq!(buf, [1, 2, 3, 4]);
//! ```

pub mod flash;
pub mod gate;
pub mod sim_flash;

use crate::hal::device_errors;

device_errors! {
    /// A weight store driver's error, mapped onto an [`ErrorKind`].
    pub trait Error;
    /// Names the error type of a store driver.
    pub trait ErrorType;
    /// What went wrong while saving or loading an image.
    pub enum ErrorKind {
        /// The image does not fit in the store or in the buffer given.
        TooLarge => "image does not fit",
        /// The storage hardware (flash controller, bus) reported a failure.
        Hardware => "storage hardware or driver failure",
        /// What was read back is not what was written (a failed write, or unreliable reads).
        Corrupted => "read back differently from what was written",
        /// Another error; the driver's own error has the details.
        Other => "other storage error",
    }
}

/// Where snapshots of the learned weights are kept between resets.
pub trait WeightStore: ErrorType {
    /// Replaces the stored image with `image`.
    fn save(&mut self, image: &[u8]) -> Result<(), Self::Error>;
    /// Copies the stored image into `buf`; `Ok(None)` if nothing is stored.
    fn load(&mut self, buf: &mut [u8]) -> Result<Option<usize>, Self::Error>;
}

impl<T: WeightStore + ?Sized> WeightStore for &mut T {
    fn save(&mut self, image: &[u8]) -> Result<(), Self::Error> {
        T::save(self, image)
    }

    fn load(&mut self, buf: &mut [u8]) -> Result<Option<usize>, Self::Error> {
        T::load(self, buf)
    }
}

/// A store in RAM of capacity N bytes (survives nothing but shows the flow under QEMU).
#[derive(Clone, Debug, Default)]
pub struct RamStore<const N: usize> {
    image: heapless::Vec<u8, N>,
    saves: u32,
}

impl<const N: usize> RamStore<N> {
    /// An empty store.
    pub const fn new() -> Self {
        Self { image: heapless::Vec::new(), saves: 0 }
    }

    /// How many images have been saved.
    pub fn saves(&self) -> u32 {
        self.saves
    }
}

impl<const N: usize> ErrorType for RamStore<N> {
    type Error = ErrorKind;
}

impl<const N: usize> WeightStore for RamStore<N> {
    fn save(&mut self, image: &[u8]) -> Result<(), ErrorKind> {
        self.image.clear();
        self.image.extend_from_slice(image).map_err(|_| ErrorKind::TooLarge)?;
        self.saves = self.saves.saturating_add(1);
        Ok(())
    }

    fn load(&mut self, buf: &mut [u8]) -> Result<Option<usize>, ErrorKind> {
        if self.image.is_empty() {
            return Ok(None);
        }
        let dst = buf.get_mut(..self.image.len()).ok_or(ErrorKind::TooLarge)?;
        dst.copy_from_slice(&self.image);
        Ok(Some(self.image.len()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use adaptrack::{Algorithm, Mode};
    use flexwing::presets::{self, WingController};

    #[test]
    fn too_large_is_reported() {
        let mut store = RamStore::<2>::new();
        assert_eq!(store.save(&[1, 2, 3]), Err(ErrorKind::TooLarge));
        store.save(&[1, 2]).unwrap();
        assert_eq!(store.load(&mut [0u8; 1]), Err(ErrorKind::TooLarge));
    }

    #[test]
    fn a_controller_survives_a_reset_through_the_store() {
        const LEN: usize = WingController::<f32>::SNAPSHOT_LEN;
        let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let mut c = WingController::<f32>::try_new(config).unwrap();
        let x = nalgebra::SVector::<f32, 5>::from(flexwing::X0_PAPER.map(|v| v as f32));
        for _ in 0..20 {
            c.tick(&x, 0.1);
        }
        let mut store = RamStore::<LEN>::new();
        let mut image = [0u8; LEN];
        c.snapshot(&mut image).unwrap();
        store.save(&image).unwrap();
        let mut rebooted = WingController::<f32>::try_new(config).unwrap();
        let mut loaded = [0u8; LEN];
        assert_eq!(store.load(&mut loaded), Ok(Some(LEN)));
        rebooted.restore(&loaded).unwrap();
        rebooted.restart();
        assert_eq!(rebooted.tracker_gain(), c.tracker_gain());
        assert_eq!(rebooted.tracker().critic_matrix(), c.tracker().critic_matrix());
    }
}
