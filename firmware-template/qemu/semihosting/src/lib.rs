//! # adaptrack-semihosting
//!
//! What the firmware workspace's QEMU binaries share (the template's `src/main.rs`, the timing
//! rig's `adaptrack-timing` and `adaptrack-probes`, the fixed-point rig's `adaptrack-fixed`):
//! - [`exit`]: leaving QEMU through semihosting, with status 0 or 1, which `cargo run`, CI and the
//!   host's tests (`tests/tests/on_target/`) see as QEMU's exit status;
//! - [`fail`]: one line `PROGRAM: MESSAGE` on the semihosting stderr, then `exit(false)`;
//! - [`fault_handlers!`]: the panic handler and cortex-m-rt's `HardFault` and `DefaultHandler`,
//!   each reporting through the binary's own `fail`;
//! - [`Line`]: a line of output built in RAM and written with one semihosting call.
//!
//! Semihosting stops a core that has no debugger attached: this is for QEMU (or a debug probe).
//! A board uses defmt and `panic-probe` instead (`boards/stm32f429i-disc/`). `no_std`, no
//! allocation; it builds on the host too (where semihosting calls are not available at run time).
#![no_std]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use core::fmt::{self, Write as _};
use core::sync::atomic::{AtomicBool, Ordering};

use cortex_m_semihosting::{debug, hio};

/// Ends the program through semihosting: under QEMU, QEMU exits with status 0 if `success`, 1
/// otherwise. Never returns (where semihosting does not end the program, the core sleeps).
pub fn exit(success: bool) -> ! {
    debug::exit(if success { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {
        cortex_m::asm::wfi();
    }
}

/// Set by the first call of [`fail_after`], so that a failure while reporting a failure exits at
/// once. (A load and a store, not a swap: the Cortex-M0 has no atomic read-modify-write, and
/// interrupts are off by then.)
static FAILING: AtomicBool = AtomicBool::new(false);

/// Reports `program: message` on the semihosting stderr, with interrupts disabled, and exits with
/// failure ([`exit`]`(false)`, status 1). A failure while reporting (a fault in the output, a
/// panic in a `Display`) exits at once, without a second report.
pub fn fail(program: &str, message: fmt::Arguments<'_>) -> ! {
    fail_after(|| {}, program, message)
}

/// [`fail`], running `first` (a log line, say) before the report, also once only.
pub fn fail_after(first: impl FnOnce(), program: &str, message: fmt::Arguments<'_>) -> ! {
    cortex_m::interrupt::disable();
    if !FAILING.load(Ordering::Relaxed) {
        FAILING.store(true, Ordering::Relaxed);
        first();
        if let Ok(mut err) = hio::hstderr() {
            let _ = writeln!(err, "{program}: {message}");
        }
    }
    exit(false)
}

/// Defines, in a binary, the panic handler and cortex-m-rt's `HardFault` and `DefaultHandler`
/// exception handlers; each calls `$fail` (a `fn(core::fmt::Arguments<'_>) -> !` of the binary,
/// usually a call of [`fail`] with its name) with:
/// - `panic: INFO` (the panic's message and location);
/// - `HardFault at pc 0x........: FRAME` (the stacked registers);
/// - `unexpected exception or interrupt IRQN`.
///
/// The binary must depend on `cortex-m-rt` (it does, for `#[entry]`).
///
/// ```ignore
/// fn fail(message: core::fmt::Arguments<'_>) -> ! {
///     adaptrack_semihosting::fail("my-firmware", message)
/// }
/// adaptrack_semihosting::fault_handlers!(fail);
/// ```
#[macro_export]
macro_rules! fault_handlers {
    ($fail:path) => {
        #[panic_handler]
        fn panic(info: &::core::panic::PanicInfo<'_>) -> ! {
            $fail(::core::format_args!("panic: {}", info))
        }

        // cortex-m-rt requires these two handlers to be `unsafe fn`; neither does anything unsafe.
        #[allow(unsafe_code)]
        #[::cortex_m_rt::exception]
        unsafe fn HardFault(frame: &::cortex_m_rt::ExceptionFrame) -> ! {
            $fail(::core::format_args!("HardFault at pc {:#010x}: {:?}", frame.pc(), frame))
        }

        #[allow(unsafe_code)]
        #[::cortex_m_rt::exception]
        unsafe fn DefaultHandler(irqn: i16) {
            $fail(::core::format_args!("unexpected exception or interrupt {}", irqn))
        }
    };
}

/// A line of output of at most N bytes, built in RAM and written to the semihosting stdout with
/// one call by [`Line::flush`] (each semihosting call is a trap to the debugger, or to QEMU).
/// Formatting more than N bytes into it fails (`fmt::Error`) and keeps what fitted.
///
/// ```
/// use core::fmt::Write as _;
/// let mut line = adaptrack_semihosting::Line::<8>::new();
/// assert!(write!(line, "t {}", 25).is_ok());
/// assert_eq!(line.as_bytes(), b"t 25");
/// assert!(write!(line, " 1234").is_err());
/// assert_eq!(line.as_bytes(), b"t 25");
/// ```
#[derive(Clone, Debug)]
pub struct Line<const N: usize> {
    buf: [u8; N],
    len: usize,
}

impl<const N: usize> Line<N> {
    /// An empty line.
    pub const fn new() -> Self {
        Self { buf: [0; N], len: 0 }
    }

    /// What the line holds so far.
    pub fn as_bytes(&self) -> &[u8] {
        self.buf.get(..self.len).unwrap_or(&[])
    }

    /// Writes the line and a newline to the semihosting stdout (best effort: a failed write is
    /// ignored) and empties it.
    pub fn flush(&mut self) {
        if let Ok(mut out) = hio::hstdout() {
            let _ = out.write_all(self.as_bytes());
            let _ = out.write_all(b"\n");
        }
        self.len = 0;
    }
}

impl<const N: usize> Default for Line<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> fmt::Write for Line<N> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len + s.len();
        let slot = self.buf.get_mut(self.len..end).ok_or(fmt::Error)?;
        slot.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}
