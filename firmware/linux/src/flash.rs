//! A NOR flash in RAM, optionally kept in a file, with the STM32G474's geometry in dual-bank
//! mode (2 KiB pages, 8-byte double-word writes, each word written once after an erase: the
//! ECC does not let a word be rewritten): `firmware::store` runs on it in firmware-host
//! exactly as on the board. [`ImageFlash::cut_after`] stops it after a number of write steps,
//! as a power cut does, for the power-loss tests.

use embedded_storage_async::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};
use std::path::PathBuf;

/// Erase page, bytes.
pub const PAGE: usize = 2048;
/// Write unit, bytes.
pub const WORD: usize = 8;

/// Why an operation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlashError {
    /// Outside the flash, or not on a word boundary.
    OutOfBounds,
    /// A word written twice without an erase between.
    NotErased,
    /// The power was cut: nothing more is done.
    PowerCut,
    /// The backing file could not be written.
    File,
}

impl NorFlashError for FlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            FlashError::OutOfBounds => NorFlashErrorKind::OutOfBounds,
            _ => NorFlashErrorKind::Other,
        }
    }
}

/// The flash's bytes, where they are kept, and the write steps left before a cut.
#[derive(Clone, Debug)]
pub struct ImageFlash {
    image: Vec<u8>,
    file: Option<PathBuf>,
    steps_left: Option<usize>,
    steps: usize,
    erases: usize,
}

impl ImageFlash {
    /// `pages` erased pages in RAM.
    pub fn erased(pages: usize) -> Self {
        Self {
            image: vec![0xFF; pages * PAGE],
            file: None,
            steps_left: None,
            steps: 0,
            erases: 0,
        }
    }

    /// `pages` pages kept in `path`: its bytes if it exists (and is that size), else erased.
    pub fn in_file(path: PathBuf, pages: usize) -> std::io::Result<Self> {
        let image = match std::fs::read(&path) {
            Ok(bytes) if bytes.len() == pages * PAGE => bytes,
            Ok(bytes) => {
                return Err(std::io::Error::other(format!(
                    "{}: {} bytes, not the store's {} ({} pages of {PAGE})",
                    path.display(),
                    bytes.len(),
                    pages * PAGE,
                    pages
                )))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => vec![0xFF; pages * PAGE],
            Err(e) => return Err(e),
        };
        Ok(Self {
            image,
            file: Some(path),
            steps_left: None,
            steps: 0,
            erases: 0,
        })
    }

    /// From now, `steps` more write steps (a word written, a page erased) and then the power
    /// is cut, in the middle of the operation that needs one more.
    pub fn cut_after(&mut self, steps: usize) {
        self.steps_left = Some(steps);
    }

    /// Write steps done so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Pages erased so far.
    pub fn erases(&self) -> usize {
        self.erases
    }

    /// The bytes, as a boot after a cut finds them.
    pub fn image(&self) -> &[u8] {
        &self.image
    }

    /// A flash holding `image` (a boot after a cut).
    pub fn of_image(image: &[u8]) -> Self {
        Self {
            image: image.to_vec(),
            file: None,
            steps_left: None,
            steps: 0,
            erases: 0,
        }
    }

    fn step(&mut self) -> Result<(), FlashError> {
        match &mut self.steps_left {
            Some(0) => Err(FlashError::PowerCut),
            Some(n) => {
                *n -= 1;
                self.steps += 1;
                Ok(())
            }
            None => {
                self.steps += 1;
                Ok(())
            }
        }
    }

    fn flush(&self) -> Result<(), FlashError> {
        match &self.file {
            Some(path) => std::fs::write(path, &self.image).map_err(|_| FlashError::File),
            None => Ok(()),
        }
    }

    fn span(
        &self,
        offset: u32,
        len: usize,
        unit: usize,
    ) -> Result<std::ops::Range<usize>, FlashError> {
        let start = offset as usize;
        let end = start.checked_add(len).ok_or(FlashError::OutOfBounds)?;
        if end > self.image.len() || !start.is_multiple_of(unit) || !len.is_multiple_of(unit) {
            return Err(FlashError::OutOfBounds);
        }
        Ok(start..end)
    }
}

impl ErrorType for ImageFlash {
    type Error = FlashError;
}

impl ReadNorFlash for ImageFlash {
    const READ_SIZE: usize = 1;

    async fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), FlashError> {
        let span = self.span(offset, bytes.len(), 1)?;
        bytes.copy_from_slice(&self.image[span]);
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.image.len()
    }
}

impl NorFlash for ImageFlash {
    const WRITE_SIZE: usize = WORD;
    const ERASE_SIZE: usize = PAGE;

    async fn erase(&mut self, from: u32, to: u32) -> Result<(), FlashError> {
        let span = self.span(from, to.saturating_sub(from) as usize, PAGE)?;
        for page in span.step_by(PAGE) {
            if let Err(e) = self.step() {
                // cut mid-erase: half the page erased, the rest as it was
                self.image[page..page + PAGE / 2].fill(0xFF);
                self.flush()?;
                return Err(e);
            }
            self.image[page..page + PAGE].fill(0xFF);
            self.erases += 1;
        }
        self.flush()
    }

    async fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), FlashError> {
        let span = self.span(offset, bytes.len(), WORD)?;
        for (k, word) in bytes.chunks(WORD).enumerate() {
            let at = span.start + k * WORD;
            if self.image[at..at + WORD].iter().any(|b| *b != 0xFF) {
                return Err(FlashError::NotErased);
            }
            if let Err(e) = self.step() {
                // cut mid-word: the word half written
                self.image[at..at + WORD / 2].copy_from_slice(&word[..WORD / 2]);
                self.flush()?;
                return Err(e);
            }
            self.image[at..at + WORD].copy_from_slice(word);
        }
        self.flush()
    }
}
