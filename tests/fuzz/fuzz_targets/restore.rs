//! Fuzz target: the snapshot restore on arbitrary bytes. It must never panic; a failed restore
//! must leave the controller untouched; an accepted image must hold finite weights and round-trip
//! bit for bit.
#![no_main]

use adaptrack::{Algorithm, Mode};
use flexwing::presets::{self, WingController};
use libfuzzer_sys::fuzz_target;

const LEN: usize = WingController::<f32>::SNAPSHOT_LEN;

fuzz_target!(|data: &[u8]| {
    let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
    let Ok(mut controller) = WingController::<f32>::try_new(config) else { return };
    let mut before = [0u8; LEN];
    let _ = controller.snapshot(&mut before);
    // Half the time, start from a valid image and corrupt it with the fuzz data, so that the checks
    // past the magic number and the CRC are reached too.
    let mut image = data.to_vec();
    if data.first().is_some_and(|b| b & 1 == 1) {
        image = before.to_vec();
        for (i, b) in data.iter().enumerate().skip(1) {
            if let Some(slot) = image.get_mut((*b as usize * 7 + i) % LEN) {
                *slot ^= data.get(i + 1).copied().unwrap_or(1);
            }
        }
    }
    match controller.restore(&image) {
        Ok(()) => {
            assert!(controller.tracker().critic_matrix().iter().all(|v| v.is_finite()));
            assert!(controller.optimizer_gain().iter().all(|v| v.is_finite()));
            let mut again = [0u8; LEN];
            controller.snapshot(&mut again).unwrap();
            assert_eq!(&again[..], &image[..]);
        }
        Err(_) => {
            let mut after = [0u8; LEN];
            let _ = controller.snapshot(&mut after);
            assert_eq!(before, after, "a failed restore changed the controller");
        }
    }
});
