//! Power-loss tests of the flash weight store (`FlashStore` on the simulated NOR flash), with real
//! snapshots of the paper's wing controller (robust preset, OTA2, f32).
//!
//! - Every cut point of a save: for every state of the log a save can start from (first save,
//!   within a page, page switch with erase, wrap-around), the power is cut at every word write
//!   and every erase step of the save (k = 0 .. steps - 1), with both torn-word models and three
//!   write sizes (1, 4 and 8 bytes). After each cut, a reboot must load the previous or the new
//!   image bit for bit (or nothing, before the first save ever completed), the image must restore
//!   into a fresh controller, and the next save must succeed.
//! - Two cuts in a row (seeded sample of pairs).
//! - A flash that is full of records, full of zeros, full of random bytes; one that reads back
//!   garbage; a record with a flipped bit; an image too large; and a record of another
//!   configuration, which the controller refuses, untouched.
//!
//! The number of cut points tried is printed (`cargo test --target <host> -- --nocapture`).
// A test fails by panicking.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use adaptrack::{Algorithm, Mode, SnapshotError};
use adaptrack_firmware::sim::{DegreesProfile, SimulatedWing};
use adaptrack_firmware::store::WeightStore;
use adaptrack_firmware::store::flash::{FlashStore, FlashStoreError};
use adaptrack_firmware::store::sim_flash::{SimFlash, SimFlashError, Torn};
use adaptrack_firmware::task::WingLoop;
use flexwing::presets::{self, WingConfig, WingController};

const LEN: usize = WingController::<f32>::SNAPSHOT_LEN;
type Image = [u8; LEN];

fn config() -> WingConfig<f32> {
    presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified)
}

fn controller() -> WingController<f32> {
    WingController::<f32>::try_new(config()).unwrap()
}

/// `n` distinct snapshots of a controller learning on the simulated wing, 25 ticks apart.
fn images(n: usize) -> Vec<Image> {
    let mut task = WingLoop::new(controller());
    let (mut wing, mut reference) = (SimulatedWing::nominal(), DegreesProfile::nominal());
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        for _ in 0..25 {
            let (mut sensor, mut bar) = wing.split();
            task.step(&mut sensor, &mut reference, &mut bar);
        }
        let mut image = [0u8; LEN];
        task.controller().snapshot(&mut image).unwrap();
        assert!(out.last() != Some(&image), "snapshots must differ");
        out.push(image);
    }
    out
}

/// What a reboot sees: a fresh store on the (powered) flash, loading.
fn load<const S: usize, const W: usize, const E: usize>(
    flash: &mut SimFlash<S, W, E>,
) -> Result<Option<Image>, FlashStoreError<SimFlashError>> {
    let mut store = FlashStore::new(flash, LEN).unwrap();
    let mut buf = [0u8; LEN];
    Ok(store.load(&mut buf)?.map(|n| {
        assert_eq!(n, LEN);
        buf
    }))
}

fn save<const S: usize, const W: usize, const E: usize>(
    flash: &mut SimFlash<S, W, E>,
    image: &Image,
) -> Result<(), FlashStoreError<SimFlashError>> {
    FlashStore::new(flash, LEN).unwrap().save(image)
}

/// A loaded image restores into a fresh controller, bit for bit.
fn assert_restores(image: &Image) {
    let mut c = controller();
    c.restore(image).unwrap();
    let mut again = [0u8; LEN];
    c.snapshot(&mut again).unwrap();
    assert_eq!(&again, image, "restore and snapshot must round-trip");
}

/// Cuts the power at every step of every save in a sequence of `saves` saves from a blank flash;
/// returns the number of cut points tried.
fn every_cut_point<const S: usize, const W: usize, const E: usize>(torn: Torn, saves: usize) -> u64 {
    let imgs = images(saves + 1);
    let mut flash = SimFlash::<S, W, E>::new();
    let mut cuts = 0u64;
    for j in 0..saves {
        let previous = j.checked_sub(1).map(|i| imgs[i]);
        let new = imgs[j];
        // The steps of a clean save from this state.
        let steps = {
            let mut probe = flash.clone();
            let before = probe.steps();
            save(&mut probe, &new).unwrap();
            probe.steps() - before
        };
        assert!(steps > 0);
        for k in 0..steps {
            let mut f = flash.clone();
            f.set_torn(torn);
            f.seed((j as u32) << 20 ^ k as u32 ^ 0x9E37_79B9);
            f.cut_power_after(k);
            let cut = save(&mut f, &new);
            assert_eq!(cut, Err(FlashStoreError::Flash(SimFlashError::PowerOff)), "save {j}, cut after {k}");
            f.power_on();
            let got = load(&mut f).unwrap_or_else(|e| panic!("save {j}, cut after {k}: load failed: {e:?}"));
            match got {
                Some(image) => {
                    assert!(image == new || Some(image) == previous, "save {j}, cut after {k}: wrong image");
                    assert_restores(&image);
                }
                None => assert!(previous.is_none(), "save {j}, cut after {k}: both images lost"),
            }
            // After the reboot the store works again, and the next save wins.
            save(&mut f, &imgs[j + 1]).unwrap_or_else(|e| panic!("save {j}, cut after {k}: recovery: {e:?}"));
            assert_eq!(load(&mut f).unwrap(), Some(imgs[j + 1]));
            cuts += 1;
        }
        save(&mut flash, &new).unwrap();
        assert_eq!(load(&mut flash).unwrap(), Some(new));
    }
    cuts
}

// Flash geometries: two pages of five slots (404-byte slots: 16 header + 4 commit + 384 image)
// with 4-byte words; an STM32F4-like byte-programmed flash with 1 KiB units (two slots a page);
// double-word (8-byte) programming as on an STM32L4/G4. `saves` covers the first save, saves
// within a page, the switch to the second page (erase) and the wrap-around to the first (erase).
#[test]
fn every_cut_point_of_every_save_keeps_the_previous_or_the_new_image() {
    let mut total = 0;
    for torn in [Torn::Partial, Torn::Arbitrary] {
        let w4 = every_cut_point::<4096, 4, 2048>(torn, 12);
        let w1 = every_cut_point::<3072, 1, 1024>(torn, 7);
        let w8 = every_cut_point::<4096, 8, 2048>(torn, 12);
        println!("cut points tried ({torn:?} torn words): write size 4: {w4}, 1: {w1}, 8: {w8}");
        total += w4 + w1 + w8;
    }
    println!("cut points tried in all: {total}");
    assert!(total > 10_000, "{total}");
}

/// xorshift64*, for the seeded samples below.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

#[test]
fn two_cuts_in_a_row_lose_nothing() {
    type Flash = SimFlash<4096, 4, 2048>;
    let imgs = images(12);
    let mut rng = Rng(0x5EED_0001);
    let mut flash = Flash::new();
    let mut pairs = 0;
    for j in 0..10 {
        for _ in 0..40 {
            let mut f = flash.clone();
            f.seed(rng.next() as u32 | 1);
            f.set_torn(if rng.below(2) == 0 { Torn::Partial } else { Torn::Arbitrary });
            f.cut_power_after(rng.below(620));
            let _ = save(&mut f, &imgs[j]);
            f.power_on();
            let after_first = load(&mut f).unwrap();
            f.cut_power_after(rng.below(620));
            let second = save(&mut f, &imgs[j + 1]);
            f.power_on();
            let after_second = load(&mut f).unwrap();
            if second.is_ok() {
                assert_eq!(after_second, Some(imgs[j + 1]));
            } else {
                assert!(after_second == after_first || after_second == Some(imgs[j + 1]), "save {j}");
            }
            if j > 0 {
                assert!(after_second.is_some(), "everything lost after two cuts (save {j})");
            }
            save(&mut f, &imgs[j + 2]).unwrap();
            assert_eq!(load(&mut f).unwrap(), Some(imgs[j + 2]));
            pairs += 1;
        }
        save(&mut flash, &imgs[j]).unwrap();
    }
    println!("pairs of cuts tried: {pairs}");
}

#[test]
fn a_full_log_wraps_and_keeps_the_newest() {
    let imgs = images(31);
    let mut flash = SimFlash::<{ 3 * 2048 }, 4, 2048>::new();
    {
        let store = FlashStore::new(&mut flash, LEN).unwrap();
        assert_eq!((store.pages(), store.slots_per_page()), (3, 5));
    }
    // 31 saves: the 15 slots fill up and the ring wraps twice; every page erase only hits old
    // records.
    for (n, image) in imgs.iter().enumerate() {
        save(&mut flash, image).unwrap();
        assert_eq!(load(&mut flash).unwrap().as_ref(), Some(image), "save {n}");
    }
    let mut store = FlashStore::new(&mut flash, LEN).unwrap();
    assert_eq!(store.newest_sequence(), Ok(Some(31)));
}

#[test]
fn an_image_too_large_is_refused_and_the_stored_one_kept() {
    let imgs = images(1);
    let mut flash = SimFlash::<4096, 4, 2048>::new();
    save(&mut flash, &imgs[0]).unwrap();
    let mut store = FlashStore::new(&mut flash, LEN).unwrap();
    assert_eq!(store.save(&[0u8; LEN + 1]), Err(FlashStoreError::TooLarge));
    let mut short = [0u8; LEN - 1];
    assert_eq!(store.load(&mut short), Err(FlashStoreError::TooLarge));
    assert_eq!(load(&mut flash).unwrap(), Some(imgs[0]));
    // A flash too small for two pages is refused when the store is built.
    assert!(FlashStore::new(SimFlash::<2048, 4, 2048>::new(), LEN).is_err());
}

#[test]
fn a_flash_full_of_zeros_or_random_bytes_holds_nothing_and_takes_a_save() {
    let imgs = images(2);
    let mut zeros = SimFlash::<4096, 4, 2048>::new();
    zeros.contents_mut().fill(0);
    assert_eq!(load(&mut zeros).unwrap(), None);
    save(&mut zeros, &imgs[0]).unwrap();
    assert_eq!(load(&mut zeros).unwrap(), Some(imgs[0]));
    for seed in 1..=50 {
        let mut random = SimFlash::<4096, 4, 2048>::new();
        random.seed(seed);
        random.fill_random();
        assert_eq!(load(&mut random).unwrap(), None, "seed {seed}");
        save(&mut random, &imgs[0]).unwrap();
        save(&mut random, &imgs[1]).unwrap();
        assert_eq!(load(&mut random).unwrap(), Some(imgs[1]), "seed {seed}");
    }
}

#[test]
fn a_flash_that_reads_back_garbage_leaves_the_controller_untouched() {
    let imgs = images(1);
    let mut flash = SimFlash::<4096, 4, 2048>::new();
    save(&mut flash, &imgs[0]).unwrap();
    flash.set_garbage_reads(true);
    let mut c = controller();
    let mut before = [0u8; LEN];
    c.snapshot(&mut before).unwrap();
    for _ in 0..50 {
        // Nothing valid is found (or the record changed between scan and copy): never an image.
        match load(&mut flash) {
            Ok(None) | Err(FlashStoreError::Corrupted) => {}
            Ok(Some(image)) => {
                assert!(c.restore(&image).is_err(), "garbage must not restore");
            }
            Err(e) => panic!("unexpected error {e:?}"),
        }
        // A save on such a flash fails its read-back check.
        assert!(save(&mut flash, &imgs[0]).is_err());
    }
    let mut after = [0u8; LEN];
    c.snapshot(&mut after).unwrap();
    assert_eq!(before, after);
}

#[test]
fn a_flipped_bit_anywhere_in_the_newest_record_falls_back_to_the_previous_one() {
    type Flash = SimFlash<4096, 4, 2048>;
    let imgs = images(2);
    let mut flash = Flash::new();
    save(&mut flash, &imgs[0]).unwrap();
    save(&mut flash, &imgs[1]).unwrap();
    // The second record is slot 1 of page 0: bytes 404 .. 808 (header, commit, image).
    let mut rng = Rng(0xF11F);
    for byte in 404..808 {
        let mut f = flash.clone();
        f.contents_mut()[byte] ^= 1 << rng.below(8);
        assert_eq!(load(&mut f).unwrap(), Some(imgs[0]), "bit flipped in byte {byte}");
    }
}

#[test]
fn a_record_of_another_configuration_is_refused_and_the_controller_untouched() {
    // The other configuration: the same wing with Algorithm 1 instead of 2.
    let other_config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Direct);
    let mut other = WingController::<f32>::try_new(other_config).unwrap();
    let x = nalgebra::SVector::<f32, 5>::from(flexwing::X0_PAPER.map(|v| v as f32));
    for _ in 0..30 {
        other.tick(&x, 0.1);
    }
    let mut foreign = [0u8; LEN];
    other.snapshot(&mut foreign).unwrap();
    let mut flash = SimFlash::<4096, 4, 2048>::new();
    save(&mut flash, &foreign).unwrap();

    // The store returns it (it does not know the format); the controller refuses it.
    let loaded = load(&mut flash).unwrap().unwrap();
    let mut c = controller();
    let mut twin = controller();
    for _ in 0..10 {
        c.tick(&x, 0.1);
        twin.tick(&x, 0.1);
    }
    let mut before = [0u8; LEN];
    c.snapshot(&mut before).unwrap();
    assert_eq!(c.restore(&loaded), Err(SnapshotError::ConfigurationMismatch));
    let mut after = [0u8; LEN];
    c.snapshot(&mut after).unwrap();
    assert_eq!(before, after, "a refused restore leaves the controller untouched");
    for _ in 0..100 {
        assert_eq!(c.tick(&x, 0.1), twin.tick(&x, 0.1));
    }
}
