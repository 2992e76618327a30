//! The two marker functions the instruction-counting plugin (`../icount-plugin/`) looks up in the
//! ELF: it counts the instructions executed from the first instruction of [`adaptrack_tick_begin`]
//! to the first instruction of [`adaptrack_tick_end`]. `no_mangle` so that the plugin finds them by
//! name; their bodies differ so that the compiler never merges them into one address.
#![allow(unsafe_code)] // `#[unsafe(no_mangle)]` only: nothing here dereferences anything.

use core::hint::black_box;

/// The begin marker: a region starts at its first instruction.
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn adaptrack_tick_begin() {
    black_box(0x7105_u32);
}

/// The end marker: the region ends at its first instruction.
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn adaptrack_tick_end() {
    black_box(0x7e4d_u32);
}

/// Runs `f` between the markers and returns its result. `black_box` on the way in and out keeps the
/// compiler from moving any of `f`'s work (its loads and stores) across a marker.
#[inline(always)]
pub fn measured<A, R>(args: A, f: impl FnOnce(A) -> R) -> R {
    adaptrack_tick_begin();
    let result = black_box(f(black_box(args)));
    adaptrack_tick_end();
    result
}
