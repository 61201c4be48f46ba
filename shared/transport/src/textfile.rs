//! Reading a small text input file (a scenario) safely: only a regular file,
//! opened without blocking (a named pipe with no writer would block
//! `open()` for ever), and at most [`MAX_INPUT_BYTES`] of it (`/dev/zero`
//! or a runaway file is refused instead of read until memory runs out).

use std::io::{self, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// The largest input file read \[bytes\] (16 MiB: a million-robot scenario
/// written out robot by robot is about 100 MB, but such a flock is a
/// `[lattice]` of a few lines).
pub const MAX_INPUT_BYTES: u64 = 16 * 1024 * 1024;

/// Reads the text of the regular file `path`, at most `limit` bytes.
///
/// Errors are `io::Error`s whose message says what is wrong (`InvalidInput`
/// for a file that is not a regular file, is too large or is not UTF-8).
pub fn read_regular(path: &Path, limit: u64) -> io::Result<String> {
    let file = std::fs::OpenOptions::new()
        .read(true)
        // a FIFO opens at once instead of waiting for a writer; on a
        // regular file the flag changes nothing
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    let meta = file.metadata()?;
    let ft = meta.file_type();
    if !ft.is_file() {
        let what = if ft.is_dir() {
            "a folder"
        } else if ft.is_fifo() {
            "a named pipe (FIFO)"
        } else if ft.is_char_device() {
            "a character device"
        } else if ft.is_block_device() {
            "a block device"
        } else if ft.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("it is {what}, not a regular file"),
        ));
    }
    let too_large = || {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("it is larger than the limit of {} MiB", limit >> 20),
        )
    };
    if meta.len() > limit {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // the file may grow while it is read: never more than the limit
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    String::from_utf8(bytes).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "it is not UTF-8 text (byte {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("flock-textfile-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_regular_file_is_read_and_anything_else_refused() {
        let d = tmp("kinds");
        let f = d.join("a.toml");
        std::fs::write(&f, "x = 1\n").unwrap();
        assert_eq!(read_regular(&f, 100).unwrap(), "x = 1\n");
        // too large
        let e = read_regular(&f, 3).unwrap_err();
        assert!(e.to_string().contains("larger than"), "{e}");
        // a folder, /dev/zero, a FIFO without a writer: refused at once
        assert!(read_regular(&d, 100)
            .unwrap_err()
            .to_string()
            .contains("a folder"));
        let e = read_regular(Path::new("/dev/zero"), MAX_INPUT_BYTES).unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
        let fifo = d.join("pipe");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a plain mkfifo on a path we own.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let t = std::time::Instant::now();
        let e = read_regular(&fifo, MAX_INPUT_BYTES).unwrap_err();
        assert!(e.to_string().contains("named pipe"), "{e}");
        assert!(t.elapsed() < std::time::Duration::from_secs(1));
        // not UTF-8
        std::fs::write(&f, [b'a', 0xff, b'b']).unwrap();
        assert!(read_regular(&f, 100)
            .unwrap_err()
            .to_string()
            .contains("UTF-8"));
        std::fs::remove_dir_all(d).ok();
    }
}
