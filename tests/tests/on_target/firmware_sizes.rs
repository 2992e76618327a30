//! Flash and static RAM of the firmware images (issue 17: every size docs/BENCHMARKS.md and
//! firmware-template/README.md quote is held by a test).
//!
//! Builds each image with its own cargo, release profile (a no-op when `firmware_qemu.rs`,
//! `timing_mcu.rs`, `fixed_firmware.rs` or the CI scripts have built it), reads its ELF section
//! headers with the `object` crate and sums them as `llvm-size` does: text = the allocated
//! read-only sections (code, read-only data, the vector table), data = the allocated writable
//! sections with contents, bss = the allocated sections without (`.bss`, `.uninit`). Flash =
//! text + data (the data's initial values live in flash), static RAM = data + bss. The stack comes
//! on top of static RAM: `firmware_qemu.rs` holds the template's high-water mark.
//!
//! Each image's flash and static RAM must be within its ratchet (the measured size plus 2 %,
//! rounded up: update it with the measured numbers in the commit message when an image changes)
//! and within its absolute goal (the memory of the MCU the image is for), which no ratchet can
//! loosen. [`IMAGES`] has both; the test prints every measured size.
//!
//! Needs the thumb targets (`scripts/ci.sh` installs them); no QEMU.

use adaptrack_tests::inner::{cargo, describe, firmware_workspace, run, target_dir};
use object::{Object, ObjectSection, SectionFlags};

/// Upper bound for building one image (a cold release build with fat LTO takes a few minutes on
/// a shared 2-core machine; the board's HAL the longest).
const BUILD_TIMEOUT_S: u32 = 1800;

const KIB: u64 = 1024;

/// A firmware image and its size limits, in bytes.
struct Image {
    /// What the image is.
    name: &'static str,
    /// Its package's folder, relative to the firmware workspace (firmware-template/).
    dir: &'static str,
    /// The cargo profile it is built with.
    profile: &'static str,
    /// The Rust target it is built for (also the first part of its path under the target
    /// directory) and its binary.
    target: &'static str,
    binary: &'static str,
    /// Ratchets (measured plus 2 %) and goals.
    flash_budget: u64,
    flash_goal: u64,
    ram_budget: u64,
    ram_goal: u64,
}

/// The images, their ratchets and goals. Measured (Rust 1.95, release profiles: opt-level 3, fat
/// LTO; the fixed-point rig at opt-level "s", profile `release-small`), flash / static RAM in bytes:
///
/// | image | text | data | bss | flash | static RAM | goal: flash / static RAM |
/// | --- | ---: | ---: | ---: | ---: | ---: | --- |
/// | firmware-template, default features (`log`) | 115 828 | 3 960 | 424 | 119 788 | 4 384 | 256 KiB / 48 KiB |
/// | the timing rig | 176 912 | 0 | 6 524 | 176 912 | 6 524 | 256 KiB / 64 KiB |
/// | the fixed-point rig, Cortex-M0 | 159 020 | 0 | 264 | 159 020 | 264 | 256 KiB / 16 KiB |
/// | the fixed-point rig, Cortex-M3 | 121 700 | 0 | 264 | 121 700 | 264 | 256 KiB / 64 KiB |
/// | board example STM32F429I-DISC1 | 99 728 | 56 | 2 504 | 99 784 | 2 560 | 1 792 KiB / 192 KiB |
///
/// (The timing rig grew by 41 KiB with its ninth run, the model learner: its own tick, matrix
/// products of the augmented state's size, unrolled.)
///
/// (Since the critic updates became types, a controller whose critics learn by a gradient update
/// no longer compiles the recursive-least-squares step, nor stores a covariance placeholder in its
/// snapshot: 17 KiB less on the Cortex-M0's fixed-point rig, 11 KiB on the M3's.)
///
/// Goals: the template fits a small STM32F4 (256 KiB of flash, 64 KiB of SRAM, of which
/// `firmware_qemu.rs` allows the stack 16 KiB); the timing firmware the same part; the
/// fixed-point firmware the micro:bit's nRF51822 (256 KiB, 16 KiB) and the LM3S6965 (256 KiB,
/// 64 KiB); the board example the STM32F429ZI's flash less the two sectors of the weight store
/// (2 048 - 256 KiB) and its 192 KiB of SRAM.
const IMAGES: [Image; 5] = [
    Image {
        name: "firmware-template (log, semihosting)",
        dir: ".",
        profile: "release",
        target: "thumbv7em-none-eabihf",
        binary: "adaptrack-firmware",
        flash_budget: 122_201,
        flash_goal: 256 * KIB,
        ram_budget: 4_472,
        ram_goal: 48 * KIB,
    },
    Image {
        name: "the timing rig",
        dir: "rigs/timing",
        profile: "release",
        target: "thumbv7em-none-eabihf",
        binary: "adaptrack-timing",
        flash_budget: 180_450,
        flash_goal: 256 * KIB,
        ram_budget: 6_651,
        ram_goal: 64 * KIB,
    },
    Image {
        name: "the fixed-point rig, Cortex-M0",
        dir: "rigs/fixed",
        profile: "release-small",
        target: "thumbv6m-none-eabi",
        binary: "adaptrack-fixed",
        flash_budget: 162_201,
        flash_goal: 256 * KIB,
        ram_budget: 270,
        ram_goal: 16 * KIB,
    },
    Image {
        name: "the fixed-point rig, Cortex-M3",
        dir: "rigs/fixed",
        profile: "release-small",
        target: "thumbv7m-none-eabi",
        binary: "adaptrack-fixed",
        flash_budget: 124_134,
        flash_goal: 256 * KIB,
        ram_budget: 270,
        ram_goal: 64 * KIB,
    },
    Image {
        name: "board example STM32F429I-DISC1",
        dir: "boards/stm32f429i-disc",
        profile: "release",
        target: "thumbv7em-none-eabihf",
        binary: "adaptrack-stm32f429i-disc",
        flash_budget: 101_780,
        flash_goal: (2048 - 256) * KIB,
        ram_budget: 2_612,
        ram_goal: 192 * KIB,
    },
];

/// An image's sizes as `llvm-size` (Berkeley format) sums them, bytes.
#[derive(Debug, Default, PartialEq, Eq)]
struct Sizes {
    text: u64,
    data: u64,
    bss: u64,
}

impl Sizes {
    fn flash(&self) -> u64 {
        self.text + self.data
    }
    fn static_ram(&self) -> u64 {
        self.data + self.bss
    }
}

/// The sizes of the ELF `bytes`.
fn sizes(bytes: &[u8]) -> Result<Sizes, String> {
    let file = object::File::parse(bytes).map_err(|e| format!("not an object file: {e}"))?;
    let mut sizes = Sizes::default();
    for section in file.sections() {
        let SectionFlags::Elf { sh_type, sh_flags } = section.flags() else {
            return Err("not an ELF file".into());
        };
        if sh_flags.0 & object::elf::SHF_ALLOC.0 == 0 {
            continue;
        }
        if sh_type == object::elf::SHT_NOBITS {
            sizes.bss += section.size();
        } else if sh_flags.0 & object::elf::SHF_WRITE.0 != 0 {
            sizes.data += section.size();
        } else {
            sizes.text += section.size();
        }
    }
    Ok(sizes)
}

/// The checks of one image's sizes against its ratchets and goals: the problems found.
fn check(image: &Image, s: &Sizes) -> Vec<String> {
    let mut problems = Vec::new();
    for (what, size, budget, goal) in [
        ("flash", s.flash(), image.flash_budget, image.flash_goal),
        ("static RAM", s.static_ram(), image.ram_budget, image.ram_goal),
    ] {
        if size > goal {
            problems.push(format!("{}: {what} {size} B, over the goal of {goal} B", image.name));
        }
        if size > budget {
            problems.push(format!("{}: {what} {size} B, over the budget of {budget} B", image.name));
        }
    }
    problems
}

/// Builds `image` (release) and returns its sizes.
fn build_and_measure(image: &Image) -> Result<Sizes, String> {
    let dir = firmware_workspace().join(image.dir);
    let out =
        run(&dir, BUILD_TIMEOUT_S, cargo(), &["build", "--profile", image.profile, "--target", image.target]);
    if !out.status.success() {
        return Err(describe(
            &format!("`cargo build --profile {}` in {}", image.profile, dir.display()),
            &out,
        ));
    }
    let elf = target_dir().join(image.target).join(image.profile).join(image.binary);
    let bytes = std::fs::read(&elf).map_err(|e| format!("{}: {e}", elf.display()))?;
    sizes(&bytes).map_err(|e| format!("{}: {e}", elf.display()))
}

#[test]
fn every_image_fits_its_ratchet_and_its_goal() {
    let mut problems = Vec::new();
    for image in &IMAGES {
        match build_and_measure(image) {
            Ok(s) => {
                println!(
                    "firmware_sizes {}: text {} data {} bss {}; flash {} B ({:.1} KiB), static RAM {} B",
                    image.name,
                    s.text,
                    s.data,
                    s.bss,
                    s.flash(),
                    s.flash() as f64 / KIB as f64,
                    s.static_ram()
                );
                problems.extend(check(image, &s));
            }
            Err(e) => problems.push(e),
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_checks_fail_over_the_budget_or_the_goal() {
    let image = &IMAGES[0];
    let at = |flash: u64, ram: u64| check(image, &Sizes { text: flash, data: 0, bss: ram });
    assert!(at(image.flash_budget, image.ram_budget).is_empty());
    assert_eq!(at(image.flash_budget + 1, image.ram_budget).len(), 1);
    assert_eq!(at(image.flash_budget, image.ram_budget + 1).len(), 1);
    // Over the goal is a failure of its own, whatever the budget says.
    let loose = Image { flash_budget: u64::MAX, ram_budget: u64::MAX, ..IMAGES[0] };
    let over = check(&loose, &Sizes { text: loose.flash_goal + 1, data: 0, bss: 0 });
    assert!(over.len() == 1 && over[0].contains("goal"), "{over:?}");
}

#[test]
fn sizes_are_summed_as_llvm_size_does() {
    // data counts in both flash (its initial values) and static RAM.
    let s = Sizes { text: 100, data: 10, bss: 1 };
    assert_eq!((s.flash(), s.static_ram()), (110, 11));
    assert!(sizes(b"not an ELF").is_err());
}
