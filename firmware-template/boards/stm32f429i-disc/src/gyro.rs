//! A placeholder [`StateSensor`] on the board's MEMS gyroscope (L3GD20, or the register-compatible
//! I3G4250D on newer boards) over SPI: it shows the real HAL types and a non-blocking-enough read
//! in the tick, not an attitude estimate.
//!
//! X = `[v_l, p, r, phi, psi]`: the roll rate p and the yaw rate r come from the gyro's x and z
//! axes (250 deg/s full scale, 8.75 mdeg/s per digit); phi and psi are their integrals over the
//! 1 ms tick (they drift); v_l, the lateral velocity, is 0 (no sensor for it). **Replace this with
//! your estimator** (IMU driver plus attitude filter, and an air-data or GNSS source for v_l)
//! before flying anything.
//!
//! One read is 7 bytes at 5.25 MHz, about 11 us of blocking SPI in the 1 kHz task; a DMA
//! transfer started at the end of each tick would take it out of the task.

use adaptrack_firmware::hal::sensor::{self, ErrorKind, StateSensor};
use embedded_hal::digital::OutputPin;
use embedded_hal::spi::SpiBus;
use nalgebra::SVector;

/// WHO_AM_I register and the answers of the L3GD20 and the I3G4250D.
const WHO_AM_I: u8 = 0x0F;
const IDS: [u8; 2] = [0xD4, 0xD3];
/// CTRL_REG1: 760 Hz output rate, power on, x, y and z enabled.
const CTRL_REG1: u8 = 0x20;
const CTRL_REG1_760HZ_XYZ: u8 = 0xCF;
/// OUT_X_L, the first of the six output registers.
const OUT_X_L: u8 = 0x28;
/// Read bit and address auto-increment bit of the SPI command byte.
const READ: u8 = 0x80;
const INCREMENT: u8 = 0x40;
/// rad/s per digit at 250 deg/s full scale (8.75 mdeg/s).
const RAD_PER_S_PER_DIGIT: f32 = 8.75e-3 * core::f32::consts::PI / 180.0;
/// The tick, s.
const TS: f32 = 1.0e-3;

/// Why a read failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, defmt::Format)]
pub enum GyroError<S, P> {
    /// The SPI bus failed.
    Spi(S),
    /// The chip-select pin failed.
    Pin(P),
    /// WHO_AM_I did not answer an L3GD20 or I3G4250D (the value read).
    NotFound(u8),
}

impl<S: core::fmt::Debug, P: core::fmt::Debug> sensor::Error for GyroError<S, P> {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Spi(_) | Self::Pin(_) => ErrorKind::Bus,
            Self::NotFound(_) => ErrorKind::Other,
        }
    }
}

/// The outcome of starting the gyro.
pub type Started<SPI, CS> = Result<
    (),
    GyroError<<SPI as embedded_hal::spi::ErrorType>::Error, <CS as embedded_hal::digital::ErrorType>::Error>,
>;

/// The placeholder sensor (see the [module docs](self)).
pub struct GyroPlaceholder<SPI, CS> {
    spi: SPI,
    cs: CS,
    phi: f32,
    psi: f32,
}

impl<SPI: SpiBus<u8>, CS: OutputPin> GyroPlaceholder<SPI, CS> {
    /// Checks WHO_AM_I and starts the gyro at 760 Hz. On failure the sensor is still returned, so
    /// that the tick runs (and reports `Bus` errors) rather than the firmware stopping.
    pub fn new(spi: SPI, cs: CS) -> (Self, Started<SPI, CS>) {
        let mut gyro = Self { spi, cs, phi: 0.0, psi: 0.0 };
        let started = gyro.start();
        (gyro, started)
    }

    fn start(&mut self) -> Result<(), GyroError<SPI::Error, CS::Error>> {
        let mut id = [READ | WHO_AM_I, 0];
        self.transfer(&mut id)?;
        if !IDS.contains(&id[1]) {
            return Err(GyroError::NotFound(id[1]));
        }
        self.transfer(&mut [CTRL_REG1, CTRL_REG1_760HZ_XYZ])
    }

    fn transfer(&mut self, buf: &mut [u8]) -> Result<(), GyroError<SPI::Error, CS::Error>> {
        self.cs.set_low().map_err(GyroError::Pin)?;
        let result = self.spi.transfer_in_place(buf).and_then(|()| self.spi.flush());
        // Release the chip even if the transfer failed.
        self.cs.set_high().map_err(GyroError::Pin)?;
        result.map_err(GyroError::Spi)
    }
}

impl<SPI: SpiBus<u8>, CS: OutputPin> sensor::ErrorType for GyroPlaceholder<SPI, CS> {
    type Error = GyroError<SPI::Error, CS::Error>;
}

impl<SPI: SpiBus<u8>, CS: OutputPin> StateSensor<5> for GyroPlaceholder<SPI, CS> {
    fn read_state(&mut self) -> Result<SVector<f32, 5>, Self::Error> {
        let mut buf = [READ | INCREMENT | OUT_X_L, 0, 0, 0, 0, 0, 0];
        self.transfer(&mut buf)?;
        let axis =
            |i: usize| f32::from(i16::from_le_bytes([buf[1 + 2 * i], buf[2 + 2 * i]])) * RAD_PER_S_PER_DIGIT;
        let (p, r) = (axis(0), axis(2));
        self.phi += p * TS;
        self.psi += r * TS;
        Ok(SVector::from([0.0, p, r, self.phi, self.psi]))
    }
}
