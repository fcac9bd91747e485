//! A recording's bytes, memory-mapped read-only: the top-level walk touches only the pages of
//! the records it looks at, so `info` on a gigabyte file reads a few megabytes. Falls back to
//! reading the file into memory where mapping is not possible (an empty file); anything but a
//! regular file (a pipe, a FIFO) is refused before either.
//!
//! A mapping sees the file as it changes: a recording still being written only grows, which
//! is safe (we map the length at open and the tail beyond a complete record is ignored);
//! a file truncated *while mapped* would fault on access — nothing in cartlab does that.

use std::fs::File;
use std::path::Path;

use super::error::RecordError;

pub(crate) struct FileBytes {
    inner: Inner,
}

enum Inner {
    Mapped { ptr: *mut libc::c_void, len: usize },
    Owned(Vec<u8>),
}

// SAFETY: the mapping is read-only and private, owned by this value and unmapped only on
// drop; sharing `&[u8]` views of it across threads is as safe as sharing a `Vec<u8>`.
unsafe impl Send for FileBytes {}
// SAFETY: as for Send: nothing writes through the mapping while it lives.
unsafe impl Sync for FileBytes {}

impl FileBytes {
    pub(crate) fn open(path: &Path) -> Result<FileBytes, RecordError> {
        // Opening a FIFO for reading waits for a writer: refuse anything but a regular file
        // before opening it.
        let meta = std::fs::metadata(path).map_err(|e| RecordError::io(path, e))?;
        if !meta.is_file() {
            return Err(RecordError::io(
                path,
                std::io::Error::other("not a regular file (a FIFO, a device or a directory)"),
            ));
        }
        let file = File::open(path).map_err(|e| RecordError::io(path, e))?;
        let len = file.metadata().map_err(|e| RecordError::io(path, e))?.len();
        let Ok(len) = usize::try_from(len) else {
            return Err(RecordError::io(path, std::io::Error::other("file too large to map")));
        };
        if len > 0 && file.metadata().map(|m| m.is_file()).unwrap_or(false) {
            use std::os::fd::AsRawFd;
            // SAFETY: a fresh read-only private mapping of an open file descriptor; the
            // result is checked against MAP_FAILED before use, and the descriptor may be
            // closed afterwards (the mapping keeps the file).
            let ptr = unsafe {
                libc::mmap(std::ptr::null_mut(), len, libc::PROT_READ, libc::MAP_PRIVATE, file.as_raw_fd(), 0)
            };
            if ptr != libc::MAP_FAILED {
                return Ok(FileBytes { inner: Inner::Mapped { ptr, len } });
            }
        }
        let bytes = std::fs::read(path).map_err(|e| RecordError::io(path, e))?;
        Ok(FileBytes { inner: Inner::Owned(bytes) })
    }

    pub(crate) fn as_slice(&self) -> &[u8] {
        match &self.inner {
            // SAFETY: `ptr` maps `len` readable bytes for as long as `self` lives.
            Inner::Mapped { ptr, len } => unsafe { std::slice::from_raw_parts(*ptr as *const u8, *len) },
            Inner::Owned(v) => v,
        }
    }
}

impl FileBytes {
    /// Gives the pages under `range` back to the kernel (`MADV_DONTNEED`) once a reader is
    /// done with them: a streaming reader's resident memory then follows what it decodes, not
    /// the file's size (the pages are the file's, clean: touched again, they are read again).
    /// Nothing for a file read into memory.
    pub(crate) fn release(&self, range: std::ops::Range<usize>) {
        let Inner::Mapped { ptr, len } = self.inner else { return };
        // SAFETY: sysconf has no preconditions.
        let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).unwrap_or(4096).max(1);
        // Whole pages inside the range only: a page shared with a record still in use stays.
        let start = range.start.div_ceil(page) * page;
        let end = (range.end.min(len) / page) * page;
        if start < end {
            // SAFETY: [start, end) lies inside the read-only private file mapping made in
            // `open`; MADV_DONTNEED on it only drops clean file pages, which a later access
            // faults in again from the file with the same bytes (no page of it was written).
            unsafe {
                libc::madvise((ptr as *mut u8).add(start).cast(), end - start, libc::MADV_DONTNEED);
            }
        }
    }
}

impl Drop for FileBytes {
    fn drop(&mut self) {
        if let Inner::Mapped { ptr, len } = self.inner {
            // SAFETY: the mapping made in `open`, unmapped once; no view outlives `self`.
            unsafe {
                libc::munmap(ptr, len);
            }
        }
    }
}
