//! [`FlashStore`]: a power-loss-safe [`WeightStore`] on any embedded-storage
//! [`NorFlash`], and [`FlashRegion`], a window of a larger flash to give it.
//!
//! # The scheme: a log of fixed-size slots over a ring of pages
//!
//! The flash is cut into **pages** (the smallest multiple of `ERASE_SIZE` that holds a slot; at
//! least two pages), each page into equal **slots** of one record each:
//!
//! | slot bytes | field |
//! |---|---|
//! | 0..4 | magic `b"ATW1"` |
//! | 4..8 | sequence number (u32 LE, 1 for the first record, +1 per save) |
//! | 8..12 | length of the image (u32 LE) |
//! | 12..16 | CRC-32 (IEEE) of sequence number, length and image |
//! | H..H+4 | commit word `0xA5C3_5A0F` (LE); H = 16 rounded up to the write size |
//! | H+C.. | the image, padded with `0xFF` to the write size; C = 4 rounded up likewise |
//!
//! A save appends a record to the first blank slot after the newest valid record in its page;
//! when the page has none, it erases the next page of the ring and writes its first slot. It
//! writes the header, then the image, then the **commit word last**, and reads the record back.
//! A record counts only if its magic, commit word and CRC are right, so:
//!
//! - a save cut short before its commit word leaves a record that does not count, and the
//!   previous record (untouched, in an earlier slot or another page) is still the newest;
//! - a cut during the erase of the next page only damages records older than the newest (which
//!   is in the current page);
//! - a torn slot is never written again before its page is erased: the next save skips it.
//!
//! [`FlashStore::load`] returns the valid record with the highest sequence number. Every word
//! is written once between erases (NOR's rule), and each page is erased only when the log wraps
//! into it, so a page of `P` bytes is erased once per `P / slot` saves (wear levelling over the
//! ring). The tests in `tests/power_loss.rs` cut the power at every word write and erase step of
//! a save and check that a load then returns the previous or the new image, bit for bit.
//!
//! The store keeps no state in RAM: every `load` and `save` scans the headers (and checks the
//! CRC of every committed record), so it is cheap to build one around a flash borrowed for a
//! moment (e.g. an unlocked flash controller) and to drop it again.
//!
//! ```
//! use adaptrack_firmware::store::flash::FlashStore;
//! use adaptrack_firmware::store::sim_flash::SimFlash;
//! use adaptrack_firmware::store::WeightStore;
//!
//! let mut flash = SimFlash::<2048, 4, 1024>::new();     // two 1 KiB pages in RAM
//! let mut store = FlashStore::new(&mut flash, 100).ok().unwrap(); // images up to 100 bytes
//! let mut buf = [0u8; 100];
//! assert_eq!(store.load(&mut buf), Ok(None));
//! store.save(&[7; 100]).unwrap();
//! store.save(&[8; 100]).unwrap();
//! assert_eq!(store.load(&mut buf), Ok(Some(100)));
//! assert_eq!(buf, [8; 100]);
//! assert_eq!(store.newest_sequence(), Ok(Some(2)));
//! ```

use core::fmt;

use embedded_storage::nor_flash::{
    ErrorType as NorErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash, check_erase,
    check_read, check_write,
};

use super::{Error, ErrorKind, ErrorType, WeightStore};

/// The record magic (format 1).
const MAGIC: [u8; 4] = *b"ATW1";
/// The commit word, written last.
const COMMIT: [u8; 4] = 0xA5C3_5A0Fu32.to_le_bytes();
/// The header's fields: magic, sequence number, length, CRC.
const HEADER: usize = 16;
/// The largest read and write size supported (the size of the stack buffers).
const CHUNK: usize = 32;

/// Why a [`FlashStore`] could not be laid out on a flash.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LayoutError {
    /// `READ_SIZE`, `WRITE_SIZE` or `ERASE_SIZE` is zero, not a power of two, or the first two
    /// exceed 32 bytes.
    UnsupportedGeometry,
    /// The flash holds fewer than two pages of one slot (header and `max_len` bytes) each.
    TooSmall,
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::UnsupportedGeometry => {
                "unsupported flash geometry (read/write size over 32 B or not a power of two)"
            }
            Self::TooSmall => "flash too small for two pages of one record each",
        })
    }
}

/// An error of a [`FlashStore`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FlashStoreError<E> {
    /// The flash driver failed (or the power went away).
    Flash(E),
    /// The image is longer than the store's `max_len`, or the buffer shorter than the record.
    TooLarge,
    /// A record read back differently: after a save (the write did not take) or during a load
    /// (the flash changed, or reads are unreliable).
    Corrupted,
    /// The sequence number would overflow (after 4 294 967 295 saves).
    Exhausted,
}

impl<E: NorFlashError> Error for FlashStoreError<E> {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Flash(_) => ErrorKind::Hardware,
            Self::TooLarge => ErrorKind::TooLarge,
            Self::Corrupted => ErrorKind::Corrupted,
            Self::Exhausted => ErrorKind::Other,
        }
    }
}

impl<E: fmt::Debug> fmt::Display for FlashStoreError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Flash(e) => write!(f, "flash error: {e:?}"),
            Self::TooLarge => f.write_str("image larger than the store's records, or buffer too short"),
            Self::Corrupted => f.write_str("record read back differently from what was written"),
            Self::Exhausted => f.write_str("sequence numbers exhausted"),
        }
    }
}

/// CRC-32 (IEEE 802.3, reflected, as zlib), fed in pieces.
#[derive(Clone, Copy, Debug)]
struct Crc32(u32);

impl Crc32 {
    fn new() -> Self {
        Self(0xFFFF_FFFF)
    }

    fn update(&mut self, bytes: &[u8]) {
        for byte in bytes {
            self.0 ^= u32::from(*byte);
            for _ in 0..8 {
                let mask = (self.0 & 1).wrapping_neg();
                self.0 = (self.0 >> 1) ^ (0xEDB8_8320 & mask);
            }
        }
    }

    fn finish(self) -> u32 {
        !self.0
    }
}

/// Where the fields of a slot are, and how the flash is cut into pages and slots.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Layout {
    /// Alignment of every field (the largest of 4, the read and the write size).
    align: u32,
    /// Bytes of the header field (16 rounded up to `align`).
    header: u32,
    /// Bytes of the commit field (4 rounded up to `align`).
    commit: u32,
    /// The longest image.
    max_len: u32,
    /// Bytes per slot.
    slot: u32,
    /// Bytes per page (a multiple of the erase size).
    page: u32,
    slots_per_page: u32,
    pages: u32,
}

const fn round_up(value: u32, to: u32) -> Option<u32> {
    match value.checked_add(to - 1) {
        Some(v) => Some(v / to * to),
        None => None,
    }
}

impl Layout {
    fn new(
        read: usize,
        write: usize,
        erase: usize,
        capacity: usize,
        max_len: usize,
    ) -> Result<Self, LayoutError> {
        let pow2 = |n: usize| n.is_power_of_two();
        if !(pow2(read) && pow2(write) && pow2(erase) && read <= CHUNK && write <= CHUNK) {
            return Err(LayoutError::UnsupportedGeometry);
        }
        let too_small = LayoutError::TooSmall;
        let align = read.max(write).max(4) as u32;
        let erase = u32::try_from(erase).map_err(|_| too_small)?;
        let capacity = u32::try_from(capacity).unwrap_or(u32::MAX);
        let max_len = u32::try_from(max_len).map_err(|_| too_small)?;
        let header = round_up(HEADER as u32, align).ok_or(too_small)?;
        let commit = round_up(4, align).ok_or(too_small)?;
        let payload = round_up(max_len, align).ok_or(too_small)?;
        let slot = header.checked_add(commit).and_then(|s| s.checked_add(payload)).ok_or(too_small)?;
        let page = round_up(slot, erase).ok_or(too_small)?;
        let pages = capacity / page;
        if pages < 2 {
            return Err(too_small);
        }
        Ok(Self { align, header, commit, max_len, slot, page, slots_per_page: page / slot, pages })
    }

    fn slot_offset(&self, page: u32, slot: u32) -> u32 {
        page * self.page + slot * self.slot
    }
}

/// A valid record found by a scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Record {
    page: u32,
    slot: u32,
    seq: u32,
    len: u32,
    crc: u32,
}

/// The power-loss-safe weight store on a [`NorFlash`] (see the [module docs](self)).
///
/// `F` is the whole flash the store may use (erase it, write it); give it a [`FlashRegion`] to
/// confine it to part of a chip. A `&mut` to a flash works too (embedded-storage implements the
/// traits for `&mut F`).
#[derive(Debug)]
pub struct FlashStore<F> {
    flash: F,
    layout: Layout,
}

impl<F: NorFlash> FlashStore<F> {
    /// A store for images of at most `max_len` bytes on `flash`. Nothing is read or written
    /// yet. Fails (handing the flash back) if the geometry is unsupported or the flash holds
    /// fewer than two pages.
    pub fn new(flash: F, max_len: usize) -> Result<Self, (F, LayoutError)> {
        match Layout::new(F::READ_SIZE, F::WRITE_SIZE, F::ERASE_SIZE, flash.capacity(), max_len) {
            Ok(layout) => Ok(Self { flash, layout }),
            Err(error) => Err((flash, error)),
        }
    }

    /// Pages in the ring (at least 2).
    pub fn pages(&self) -> u32 {
        self.layout.pages
    }

    /// Records per page.
    pub fn slots_per_page(&self) -> u32 {
        self.layout.slots_per_page
    }

    /// Bytes per page (a multiple of the flash's erase size).
    pub fn page_bytes(&self) -> u32 {
        self.layout.page
    }

    /// The flash.
    pub fn flash(&self) -> &F {
        &self.flash
    }

    /// The flash, mutably (for tests that corrupt it).
    pub fn flash_mut(&mut self) -> &mut F {
        &mut self.flash
    }

    /// Gives the flash back.
    pub fn release(self) -> F {
        self.flash
    }

    /// The sequence number of the newest valid record, `None` if there is none.
    pub fn newest_sequence(&mut self) -> Result<Option<u32>, FlashStoreError<F::Error>> {
        Ok(self.newest()?.map(|r| r.seq))
    }

    /// True if the next [`WeightStore::save`] has to erase a page first (the slow part: 1 to 4
    /// seconds for a 128 KiB sector of an STM32F4; firmware can defer such a save to a quiet
    /// moment).
    pub fn next_save_erases(&mut self) -> Result<bool, FlashStoreError<F::Error>> {
        Ok(self.target()?.2)
    }

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), FlashStoreError<F::Error>> {
        self.flash.read(offset, bytes).map_err(FlashStoreError::Flash)
    }

    /// Feeds `len` bytes of flash from `offset` to `each`, in chunks of at most [`CHUNK`] bytes
    /// (every read aligned: `len` is rounded up to the alignment, `each` sees only `len` bytes).
    /// Stops early, returning false, when `each` does.
    fn for_chunks(
        &mut self,
        offset: u32,
        len: u32,
        mut each: impl FnMut(&[u8]) -> bool,
    ) -> Result<bool, FlashStoreError<F::Error>> {
        let mut buf = [0u8; CHUNK];
        let mut done = 0u32;
        while done < len {
            let want = (len - done).min(CHUNK as u32);
            let aligned = round_up(want, self.layout.align).unwrap_or(CHUNK as u32).min(CHUNK as u32);
            let chunk = buf.get_mut(..aligned as usize).ok_or(FlashStoreError::Corrupted)?;
            self.read(offset + done, chunk)?;
            if !each(chunk.get(..want as usize).unwrap_or(&[])) {
                return Ok(false);
            }
            done += want;
        }
        Ok(true)
    }

    /// The record in a slot, if it is valid.
    fn record_at(&mut self, page: u32, slot: u32) -> Result<Option<Record>, FlashStoreError<F::Error>> {
        let l = self.layout;
        let at = l.slot_offset(page, slot);
        let mut head = [0u8; 2 * CHUNK];
        let head = head.get_mut(..(l.header + l.commit) as usize).ok_or(FlashStoreError::Corrupted)?;
        self.read(at, head)?;
        let word = |i: usize| -> [u8; 4] {
            let mut w = [0u8; 4];
            if let Some(src) = head.get(i..i + 4) {
                w.copy_from_slice(src);
            }
            w
        };
        if word(0) != MAGIC || word(l.header as usize) != COMMIT {
            return Ok(None);
        }
        let (seq, len, crc) =
            (u32::from_le_bytes(word(4)), u32::from_le_bytes(word(8)), u32::from_le_bytes(word(12)));
        if len > l.max_len {
            return Ok(None);
        }
        let mut sum = Crc32::new();
        sum.update(&seq.to_le_bytes());
        sum.update(&len.to_le_bytes());
        self.for_chunks(at + l.header + l.commit, len, |chunk| {
            sum.update(chunk);
            true
        })?;
        Ok((sum.finish() == crc).then_some(Record { page, slot, seq, len, crc }))
    }

    /// The valid record with the highest sequence number (the first of equals in flash order).
    fn newest(&mut self) -> Result<Option<Record>, FlashStoreError<F::Error>> {
        let mut newest: Option<Record> = None;
        for page in 0..self.layout.pages {
            for slot in 0..self.layout.slots_per_page {
                if let Some(r) = self.record_at(page, slot)?
                    && newest.is_none_or(|n| r.seq > n.seq)
                {
                    newest = Some(r);
                }
            }
        }
        Ok(newest)
    }

    /// True if `len` bytes from `offset` all read `0xFF`.
    fn blank(&mut self, offset: u32, len: u32) -> Result<bool, FlashStoreError<F::Error>> {
        self.for_chunks(offset, len, |chunk| chunk.iter().all(|b| *b == 0xFF))
    }

    /// Where the next record goes: (page, slot, erase the page first, sequence number).
    fn target(&mut self) -> Result<(u32, u32, bool, u32), FlashStoreError<F::Error>> {
        let l = self.layout;
        let Some(newest) = self.newest()? else {
            // Nothing valid anywhere: start over at page 0 (erased first unless it is blank).
            let blank = self.blank(0, l.page)?;
            return Ok((0, 0, !blank, 1));
        };
        let seq = newest.seq.checked_add(1).ok_or(FlashStoreError::Exhausted)?;
        for slot in newest.slot + 1..l.slots_per_page {
            if self.blank(l.slot_offset(newest.page, slot), l.slot)? {
                return Ok((newest.page, slot, false, seq));
            }
        }
        Ok(((newest.page + 1) % l.pages, 0, true, seq))
    }

    /// Writes `bytes` at `offset`, the last partial word padded with `0xFF`.
    fn write_padded(&mut self, offset: u32, bytes: &[u8]) -> Result<(), FlashStoreError<F::Error>> {
        let align = self.layout.align as usize;
        let whole = bytes.len() / align * align;
        let (head, tail) = bytes.split_at(whole);
        if !head.is_empty() {
            self.flash.write(offset, head).map_err(FlashStoreError::Flash)?;
        }
        if !tail.is_empty() {
            let mut buf = [0xFFu8; CHUNK];
            if let Some(dst) = buf.get_mut(..tail.len()) {
                dst.copy_from_slice(tail);
            }
            let word = buf.get(..align).ok_or(FlashStoreError::Corrupted)?;
            self.flash.write(offset + whole as u32, word).map_err(FlashStoreError::Flash)?;
        }
        Ok(())
    }
}

impl<F: NorFlash> ErrorType for FlashStore<F> {
    type Error = FlashStoreError<F::Error>;
}

impl<F: NorFlash> WeightStore for FlashStore<F> {
    /// Appends `image` as a new record (see the [module docs](self)); on success it is what
    /// [`WeightStore::load`] returns, and a power cut at any point of the save leaves the previous
    /// record loadable.
    fn save(&mut self, image: &[u8]) -> Result<(), Self::Error> {
        let l = self.layout;
        let len = u32::try_from(image.len()).map_err(|_| FlashStoreError::TooLarge)?;
        if len > l.max_len {
            return Err(FlashStoreError::TooLarge);
        }
        let (page, slot, erase, seq) = self.target()?;
        if erase {
            let from = page * l.page;
            self.flash.erase(from, from + l.page).map_err(FlashStoreError::Flash)?;
        }
        let mut sum = Crc32::new();
        sum.update(&seq.to_le_bytes());
        sum.update(&len.to_le_bytes());
        sum.update(image);
        let crc = sum.finish();

        let at = l.slot_offset(page, slot);
        let mut header = [0u8; HEADER];
        for (dst, src) in
            header.chunks_exact_mut(4).zip([MAGIC, seq.to_le_bytes(), len.to_le_bytes(), crc.to_le_bytes()])
        {
            dst.copy_from_slice(&src);
        }
        self.write_padded(at, &header)?;
        self.write_padded(at + l.header + l.commit, image)?;
        self.write_padded(at + l.header, &COMMIT)?;

        // Read it back: header, commit and CRC, then the image itself.
        let expected = Record { page, slot, seq, len, crc };
        if self.record_at(page, slot)? != Some(expected) {
            return Err(FlashStoreError::Corrupted);
        }
        let mut rest = image;
        let same = self.for_chunks(at + l.header + l.commit, len, |chunk| {
            let (want, next) = rest.split_at(chunk.len().min(rest.len()));
            rest = next;
            want == chunk
        })?;
        if same { Ok(()) } else { Err(FlashStoreError::Corrupted) }
    }

    /// Copies the newest valid record into `buf`; `Ok(None)` if the flash holds none (blank,
    /// erased, torn or garbage). The record is checked again after it is copied.
    fn load(&mut self, buf: &mut [u8]) -> Result<Option<usize>, Self::Error> {
        let Some(record) = self.newest()? else { return Ok(None) };
        let len = record.len as usize;
        let dst = buf.get_mut(..len).ok_or(FlashStoreError::TooLarge)?;
        let at = self.layout.slot_offset(record.page, record.slot) + self.layout.header + self.layout.commit;
        let mut sum = Crc32::new();
        sum.update(&record.seq.to_le_bytes());
        sum.update(&record.len.to_le_bytes());
        let mut rest = &mut dst[..];
        self.for_chunks(at, record.len, |chunk| {
            match core::mem::take(&mut rest).split_at_mut_checked(chunk.len()) {
                Some((out, next)) => {
                    out.copy_from_slice(chunk);
                    rest = next;
                    true
                }
                None => false,
            }
        })?;
        sum.update(dst);
        if sum.finish() == record.crc { Ok(Some(len)) } else { Err(FlashStoreError::Corrupted) }
    }
}

/// An error of a [`FlashRegion`]: outside the region, misaligned, or the flash's own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RegionError<E> {
    /// Offset or length not aligned to the flash's read, write or erase size.
    NotAligned,
    /// Outside the region.
    OutOfBounds,
    /// The flash driver's error.
    Flash(E),
}

impl<E: NorFlashError> NorFlashError for RegionError<E> {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            Self::NotAligned => NorFlashErrorKind::NotAligned,
            Self::OutOfBounds => NorFlashErrorKind::OutOfBounds,
            Self::Flash(e) => e.kind(),
        }
    }
}

impl<E> From<NorFlashErrorKind> for RegionError<E> {
    fn from(kind: NorFlashErrorKind) -> Self {
        match kind {
            NorFlashErrorKind::NotAligned => Self::NotAligned,
            _ => Self::OutOfBounds,
        }
    }
}

/// The part `start .. start + len` of a flash, as a flash of its own (offsets from `start`).
///
/// ```
/// use adaptrack_firmware::store::flash::FlashRegion;
/// use adaptrack_firmware::store::sim_flash::SimFlash;
/// use embedded_storage::nor_flash::{NorFlash, ReadNorFlash};
///
/// let mut chip = SimFlash::<4096, 4, 1024>::new();
/// let mut region = FlashRegion::new(&mut chip, 2048, 2048).ok().unwrap(); // the last two units
/// region.write(0, &[0; 4]).unwrap();
/// assert!(region.write(2048, &[0; 4]).is_err()); // outside the region
/// assert_eq!(region.capacity(), 2048);
/// assert_eq!(chip.contents()[2048], 0);
/// ```
#[derive(Debug)]
pub struct FlashRegion<F> {
    flash: F,
    start: u32,
    len: u32,
}

impl<F: NorFlash> FlashRegion<F> {
    /// The region `start .. start + len` of `flash`; both multiples of the erase size, inside the
    /// flash and not empty. Otherwise the flash is handed back.
    pub fn new(flash: F, start: u32, len: u32) -> Result<Self, F> {
        let erase = F::ERASE_SIZE as u64;
        let end = u64::from(start) + u64::from(len);
        let ok = len > 0
            && erase > 0
            && u64::from(start) % erase == 0
            && u64::from(len) % erase == 0
            && end <= flash.capacity() as u64;
        if ok { Ok(Self { flash, start, len }) } else { Err(flash) }
    }

    /// Gives the flash back.
    pub fn release(self) -> F {
        self.flash
    }
}

impl<F: NorFlash> NorErrorType for FlashRegion<F> {
    type Error = RegionError<F::Error>;
}

impl<F: NorFlash> ReadNorFlash for FlashRegion<F> {
    const READ_SIZE: usize = F::READ_SIZE;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        check_read(self, offset, bytes.len())?;
        self.flash.read(self.start + offset, bytes).map_err(RegionError::Flash)
    }

    fn capacity(&self) -> usize {
        self.len as usize
    }
}

impl<F: NorFlash> NorFlash for FlashRegion<F> {
    const WRITE_SIZE: usize = F::WRITE_SIZE;
    const ERASE_SIZE: usize = F::ERASE_SIZE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        check_erase(self, from, to)?;
        self.flash.erase(self.start + from, self.start + to).map_err(RegionError::Flash)
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        check_write(self, offset, bytes.len())?;
        self.flash.write(self.start + offset, bytes).map_err(RegionError::Flash)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::sim_flash::{SimFlash, SimFlashError};

    #[test]
    fn crc_matches_zlib() {
        let mut c = Crc32::new();
        c.update(b"1234");
        c.update(b"56789");
        assert_eq!(c.finish(), 0xCBF4_3926);
        assert_eq!(adaptrack::snapshot::crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn layout_of_an_stm32f4_sector_pair_and_of_the_qemu_flash() {
        // STM32F4 (stm32f4xx-hal): write 1 byte, erase 128 KiB; the wing's 384-byte snapshot.
        let f4 = Layout::new(1, 1, 128 * 1024, 256 * 1024, 384).unwrap();
        assert_eq!((f4.slot, f4.page, f4.slots_per_page, f4.pages), (404, 131_072, 324, 2));
        // A flash programmed in 8-byte double words (STM32L4/G4), 2 KiB pages.
        let l4 = Layout::new(8, 8, 2048, 8192, 384).unwrap();
        assert_eq!((l4.header, l4.commit, l4.slot, l4.slots_per_page, l4.pages), (16, 8, 408, 5, 4));
        // Slot larger than an erase unit: pages of several units.
        let big = Layout::new(1, 4, 256, 4096, 600).unwrap();
        assert_eq!((big.page, big.pages), (768, 5));
        assert_eq!(Layout::new(1, 4, 1024, 1024, 100), Err(LayoutError::TooSmall));
        assert_eq!(Layout::new(1, 64, 1024, 8192, 100), Err(LayoutError::UnsupportedGeometry));
        assert_eq!(Layout::new(1, 3, 1024, 8192, 100), Err(LayoutError::UnsupportedGeometry));
        assert_eq!(Layout::new(1, 4, 1024, 8192, usize::MAX), Err(LayoutError::TooSmall));
    }

    #[test]
    fn the_log_wraps_around_the_ring_and_erases_a_page_once_per_lap() {
        let mut flash = SimFlash::<{ 3 * 256 }, 4, 256>::new();
        let mut store = FlashStore::new(&mut flash, 40).unwrap();
        assert_eq!((store.pages(), store.slots_per_page()), (3, 4)); // 64-byte slots
        let mut buf = [0u8; 40];
        for n in 1..=40u8 {
            let erases = store.next_save_erases().unwrap();
            assert_eq!(erases, n > 4 && n % 4 == 1, "save {n}");
            store.save(&[n; 33][..usize::from(n % 7) + 27]).unwrap();
            let got = store.load(&mut buf).unwrap().unwrap();
            assert_eq!(&buf[..got], &[n; 33][..usize::from(n % 7) + 27]);
            assert_eq!(store.newest_sequence(), Ok(Some(u32::from(n))));
        }
    }

    #[test]
    fn the_commit_word_is_written_last() {
        // A cut at any step before the last leaves the commit word blank, so a torn record never
        // counts, whatever its CRC happens to be.
        let image = [0x5Au8; 40];
        let steps = {
            let mut f = SimFlash::<512, 4, 256>::new();
            FlashStore::new(&mut f, 40).unwrap().save(&image).unwrap();
            f.steps()
        };
        assert_eq!(steps, 4 + 1 + 10);
        for k in 0..steps - 1 {
            let mut f = SimFlash::<512, 4, 256>::new();
            f.cut_power_after(k);
            assert!(FlashStore::new(&mut f, 40).unwrap().save(&image).is_err());
            assert_eq!(&f.contents()[16..20], &[0xFF; 4], "cut after {k}");
        }
    }

    /// Two 256-byte pages of four 60-byte slots (16-byte header, 4-byte commit word, 40 bytes of
    /// image), written in 4-byte words.
    type Two = SimFlash<512, 4, 256>;

    /// Offset of a slot of [`Two`].
    fn slot(page: usize, slot: usize) -> usize {
        page * 256 + slot * 60
    }

    /// Writes into the slot at `at` of a [`Two`] a valid record of `image` with sequence number
    /// `seq`, as the module docs lay it out (without going through a save).
    fn craft(flash: &mut Two, at: usize, seq: u32, image: &[u8]) {
        let len = image.len() as u32;
        let mut sum = Crc32::new();
        sum.update(&seq.to_le_bytes());
        sum.update(&len.to_le_bytes());
        sum.update(image);
        let c = flash.contents_mut();
        c[at..at + 4].copy_from_slice(&MAGIC);
        c[at + 4..at + 8].copy_from_slice(&seq.to_le_bytes());
        c[at + 8..at + 12].copy_from_slice(&len.to_le_bytes());
        c[at + 12..at + 16].copy_from_slice(&sum.finish().to_le_bytes());
        c[at + 16..at + 20].copy_from_slice(&COMMIT);
        c[at + 20..at + 20 + image.len()].copy_from_slice(image);
    }

    /// What a load of `flash` returns, with the newest sequence number.
    fn loaded(flash: &mut Two) -> (Option<std::vec::Vec<u8>>, Option<u32>) {
        let mut store = FlashStore::new(flash, 40).unwrap();
        let mut buf = [0u8; 40];
        let got = store.load(&mut buf).unwrap().map(|n| buf[..n].to_vec());
        (got, store.newest_sequence().unwrap())
    }

    #[test]
    fn records_are_laid_out_as_documented_one_slot_after_another() {
        let mut saved = Two::new();
        let mut store = FlashStore::new(&mut saved, 40).unwrap();
        assert_eq!((store.pages(), store.slots_per_page(), store.page_bytes()), (2, 4, 256));
        store.save(&[1, 2, 3, 4, 5]).unwrap();
        store.save(&[9; 40]).unwrap();
        assert_eq!(&store.flash().contents()[..4], b"ATW1");
        let mut crafted = Two::new();
        craft(&mut crafted, slot(0, 0), 1, &[1, 2, 3, 4, 5]);
        craft(&mut crafted, slot(0, 1), 2, &[9; 40]);
        // The image's last partial word is padded with 0xFF; everything else stays erased.
        assert_eq!(&saved.contents()[25..28], &[0xFF; 3]);
        assert_eq!(saved.contents(), crafted.contents());
    }

    #[test]
    fn a_record_counts_only_with_its_magic_commit_word_length_and_crc() {
        let mut good = Two::new();
        craft(&mut good, slot(0, 0), 1, &[1; 40]);
        craft(&mut good, slot(0, 1), 2, &[2; 7]);
        assert_eq!(loaded(&mut good.clone()), (Some(std::vec![2; 7]), Some(2)));
        let at = slot(0, 1);
        // Magic, sequence number, length, CRC, commit word, image: one byte of each changed.
        for byte in [at, at + 4, at + 8, at + 12, at + 16, at + 20, at + 26] {
            let mut bad = good.clone();
            bad.contents_mut()[byte] ^= 0x01;
            assert_eq!(loaded(&mut bad), (Some(std::vec![1; 40]), Some(1)), "byte {byte} changed");
        }
        // A length beyond the store's images, with a CRC that matches it, does not count either.
        let mut long = good.clone();
        craft(&mut long, at, 2, &[2; 41]);
        assert_eq!(loaded(&mut long), (Some(std::vec![1; 40]), Some(1)));
    }

    #[test]
    fn the_highest_sequence_number_wins_wherever_it_is_and_the_first_of_equals() {
        let mut flash = Two::new();
        craft(&mut flash, slot(0, 0), 9, &[9]);
        craft(&mut flash, slot(1, 0), 3, &[3]);
        craft(&mut flash, slot(1, 1), 4, &[4]);
        assert_eq!(loaded(&mut flash), (Some(std::vec![9]), Some(9)));
        // Two records with one sequence number (no save writes that): the first in flash order.
        let mut twins = Two::new();
        craft(&mut twins, slot(0, 1), 5, &[51]);
        craft(&mut twins, slot(1, 0), 5, &[52]);
        assert_eq!(loaded(&mut twins), (Some(std::vec![51]), Some(5)));
    }

    #[test]
    fn the_next_save_skips_a_torn_slot_and_wraps_into_the_next_page() {
        let mut flash = Two::new();
        craft(&mut flash, slot(0, 0), 1, &[1]);
        flash.contents_mut()[slot(0, 1) + 30] = 0; // a torn save left one byte of slot 1 written
        let mut store = FlashStore::new(&mut flash, 40).unwrap();
        assert_eq!(store.next_save_erases(), Ok(false));
        store.save(&[2]).unwrap();
        assert_eq!(&flash.contents()[slot(0, 2)..slot(0, 2) + 8], b"ATW1\x02\0\0\0");
        // The newest record in the last slot of the last page: the next save erases page 0.
        let mut flash = Two::new();
        craft(&mut flash, slot(0, 0), 6, &[6]);
        craft(&mut flash, slot(1, 3), 7, &[7]);
        let mut store = FlashStore::new(&mut flash, 40).unwrap();
        assert_eq!(store.next_save_erases(), Ok(true));
        store.save(&[8]).unwrap();
        assert_eq!(&flash.contents()[..8], b"ATW1\x08\0\0\0");
        assert!(flash.contents()[slot(0, 1)..256].iter().all(|b| *b == 0xFF), "page 0 erased");
        assert_eq!(loaded(&mut flash), (Some(std::vec![8]), Some(8)));
    }

    #[test]
    fn a_flash_without_a_record_is_erased_before_the_first_save_unless_page_0_is_blank() {
        let mut blank = Two::new();
        assert_eq!(FlashStore::new(&mut blank, 40).unwrap().next_save_erases(), Ok(false));
        for dirty in [0, 255, 256, 511] {
            let mut flash = Two::new();
            flash.contents_mut()[dirty] = 0x7F;
            let mut store = FlashStore::new(&mut flash, 40).unwrap();
            assert_eq!(store.next_save_erases(), Ok(dirty < 256), "byte {dirty} written");
            store.save(&[3; 10]).unwrap();
            assert_eq!(loaded(&mut flash), (Some(std::vec![3; 10]), Some(1)), "byte {dirty} written");
        }
    }

    #[test]
    fn the_sequence_number_never_wraps() {
        let mut flash = Two::new();
        craft(&mut flash, slot(0, 0), u32::MAX, &[1, 2]);
        let mut store = FlashStore::new(&mut flash, 40).unwrap();
        assert_eq!(store.next_save_erases(), Err(FlashStoreError::Exhausted));
        assert_eq!(store.save(&[3]), Err(FlashStoreError::Exhausted));
        assert_eq!(loaded(&mut flash), (Some(std::vec![1, 2]), Some(u32::MAX)));
    }

    #[test]
    fn an_image_up_to_max_len_is_stored_and_a_buffer_must_hold_it() {
        let mut flash = Two::new();
        let mut store = FlashStore::new(&mut flash, 40).unwrap();
        assert_eq!(store.save(&[5; 41]), Err(FlashStoreError::TooLarge));
        assert_eq!(store.newest_sequence(), Ok(None));
        store.save(&[5; 40]).unwrap();
        assert_eq!(store.load(&mut [0; 39]), Err(FlashStoreError::TooLarge));
        let mut buf = [0xEEu8; 64];
        assert_eq!(store.load(&mut buf), Ok(Some(40)));
        assert_eq!((&buf[..40], &buf[40..]), (&[5; 40][..], &[0xEE; 24][..]));
    }

    #[test]
    fn a_save_that_does_not_read_back_as_written_fails() {
        let mut flash = Two::new();
        flash.set_garbage_reads(true);
        assert_eq!(FlashStore::new(&mut flash, 40).unwrap().save(&[1; 12]), Err(FlashStoreError::Corrupted));
    }

    #[test]
    fn wider_words_pad_every_field_and_keep_the_image_exact() {
        let mut flash = SimFlash::<2048, 8, 512>::new();
        let mut store = FlashStore::new(&mut flash, 13).unwrap();
        assert_eq!((store.pages(), store.slots_per_page(), store.page_bytes()), (4, 12, 512));
        store.save(&[0xA1; 13]).unwrap();
        store.save(&[0xB2; 9]).unwrap();
        let mut buf = [0u8; 13];
        assert_eq!(store.load(&mut buf), Ok(Some(9)));
        assert_eq!(&buf[..9], &[0xB2; 9]);
        let c = *flash.contents();
        // Slots of 16 (header) + 8 (commit word) + 16 (image) bytes.
        assert_eq!((&c[16..20], &c[20..24]), (&COMMIT[..], &[0xFF; 4][..]));
        assert_eq!((&c[24..37], &c[37..40]), (&[0xA1; 13][..], &[0xFF; 3][..]));
        assert_eq!(&c[40..44], b"ATW1");
    }

    #[test]
    fn the_widest_words_supported_make_a_header_and_a_commit_word_of_one_word_each() {
        // 32-byte words (the widest a store takes): 32 + 32 + 64 bytes a slot.
        let mut flash = SimFlash::<4096, 32, 1024>::new();
        let mut store = FlashStore::new(&mut flash, 40).unwrap();
        assert_eq!((store.pages(), store.slots_per_page(), store.page_bytes()), (4, 8, 1024));
        store.save(&[0xC3; 40]).unwrap();
        store.save(&[0xD4; 33]).unwrap();
        let mut buf = [0u8; 40];
        assert_eq!(store.load(&mut buf), Ok(Some(33)));
        assert_eq!(&buf[..33], &[0xD4; 33]);
        let c = *flash.contents();
        assert_eq!(
            (&c[..4], &c[16..32], &c[32..36], &c[36..64]),
            (&b"ATW1"[..], &[0xFF; 16][..], &COMMIT[..], &[0xFF; 28][..])
        );
        assert_eq!(
            (&c[64..104], &c[104..128], &c[128..132]),
            (&[0xC3; 40][..], &[0xFF; 24][..], &b"ATW1"[..])
        );
    }

    #[test]
    fn the_store_hands_out_and_back_the_flash_it_was_given() {
        let mut store = FlashStore::new(Two::new(), 40).unwrap();
        store.save(&[4; 4]).unwrap();
        store.flash_mut().contents_mut()[slot(0, 0) + 20] = 0; // the image changed under the CRC
        let mut buf = [0u8; 40];
        assert_eq!(store.load(&mut buf), Ok(None));
        let flash = store.release();
        assert_eq!((&flash.contents()[..4], flash.contents()[20]), (&b"ATW1"[..], 0));
    }

    #[test]
    fn errors_say_what_went_wrong_and_map_to_their_kind() {
        use std::string::ToString;
        let layout = [
            (
                LayoutError::UnsupportedGeometry,
                "unsupported flash geometry (read/write size over 32 B or not a power of two)",
            ),
            (LayoutError::TooSmall, "flash too small for two pages of one record each"),
        ];
        for (error, text) in layout {
            assert_eq!(error.to_string(), text);
        }
        let store = [
            (FlashStoreError::Flash(SimFlashError::PowerOff), "flash error: PowerOff", ErrorKind::Hardware),
            (
                FlashStoreError::TooLarge,
                "image larger than the store's records, or buffer too short",
                ErrorKind::TooLarge,
            ),
            (
                FlashStoreError::Corrupted,
                "record read back differently from what was written",
                ErrorKind::Corrupted,
            ),
            (FlashStoreError::Exhausted, "sequence numbers exhausted", ErrorKind::Other),
        ];
        for (error, text, kind) in store {
            assert_eq!((error.to_string().as_str(), error.kind()), (text, kind));
        }
        let region = [
            (RegionError::NotAligned, NorFlashErrorKind::NotAligned),
            (RegionError::OutOfBounds, NorFlashErrorKind::OutOfBounds),
            (RegionError::Flash(SimFlashError::NotAligned), NorFlashErrorKind::NotAligned),
            (RegionError::Flash(SimFlashError::NotErased), NorFlashErrorKind::Other),
        ];
        for (error, kind) in region {
            assert_eq!(error.kind(), kind, "{error:?}");
        }
    }

    #[test]
    fn a_region_is_the_flash_shifted_by_its_start() {
        let mut chip = SimFlash::<4096, 4, 1024>::new();
        chip.contents_mut()[2048..3072].fill(0);
        let mut r = FlashRegion::new(&mut chip, 1024, 2048).unwrap();
        assert_eq!(r.capacity(), 2048);
        r.write(4, &[1, 2, 3, 4]).unwrap();
        let mut word = [0u8; 4];
        r.read(4, &mut word).unwrap();
        assert_eq!(word, [1, 2, 3, 4]);
        r.erase(1024, 2048).unwrap();
        let chip = r.release();
        assert_eq!(
            &chip.contents()[1024..1036],
            &[0xFF, 0xFF, 0xFF, 0xFF, 1, 2, 3, 4, 0xFF, 0xFF, 0xFF, 0xFF]
        );
        assert!(chip.contents()[2048..3072].iter().all(|b| *b == 0xFF), "the region's second unit erased");
    }

    #[test]
    fn region_bounds() {
        let mut chip = SimFlash::<4096, 4, 1024>::new();
        assert!(FlashRegion::new(&mut chip, 1000, 1024).is_err());
        assert!(FlashRegion::new(&mut chip, 3072, 2048).is_err());
        assert!(FlashRegion::new(&mut chip, 0, 0).is_err());
        let mut r = FlashRegion::new(&mut chip, 1024, 2048).unwrap();
        assert_eq!(r.erase(0, 1024), Ok(()));
        assert_eq!(r.erase(1024, 3072), Err(RegionError::OutOfBounds));
        assert_eq!(r.write(2, &[0; 4]), Err(RegionError::NotAligned));
        let mut word = [0u8; 4];
        assert_eq!(r.read(2046, &mut word), Err(RegionError::OutOfBounds));
    }
}
