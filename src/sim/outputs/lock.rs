//! The exclusive lock a run holds on its output directory.
//!
//! `DIR/.swarmcover.lock` is opened (created if missing, never truncated before it is
//! locked) and locked with [`std::fs::File::try_lock`] (an advisory `flock` on Unix); the
//! holder then writes who it is (process id, start time, version) into it. A second run
//! into `DIR`, in this process or another, fails within [`LOCK_GRACE`] with
//! [`Error::OutputLocked`], which names the directory and what the lock file says about the
//! holder. The grace is for locks just released: a child process that another thread of
//! this process is spawning holds a copy of every open descriptor, the lock's included,
//! from its fork until its exec closes them, so a lock released and taken again in that
//! window (a test binary running runs beside tests that start commands) would read as
//! held for those few milliseconds. The lock is
//! released when the [`DirLock`] is dropped or the process ends, however it ends; the file
//! itself stays (removing it would let two runs lock two different files of one name).

use crate::atomic_file::io_error;
use crate::error::{Error, Result};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// How long a lock found held is retried before the run fails with [`Error::OutputLocked`]
/// (see the module docs). A real holder is a run that lasts far longer.
pub const LOCK_GRACE: std::time::Duration = std::time::Duration::from_millis(500);

/// Name of the lock file inside an output directory.
pub const LOCK_FILE: &str = ".swarmcover.lock";

/// An output directory held by this run; see the module docs.
#[derive(Debug)]
pub struct DirLock {
    _file: File,
    path: PathBuf,
}

impl DirLock {
    /// Locks `dir` (which must exist), or errors if another run still holds it after
    /// [`LOCK_GRACE`].
    pub fn acquire(dir: &Path) -> Result<DirLock> {
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io_error(&path))?;
        let start = std::time::Instant::now();
        loop {
            match file.try_lock() {
                Ok(()) => break,
                Err(TryLockError::WouldBlock) if start.elapsed() < LOCK_GRACE => {
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                Err(TryLockError::WouldBlock) => {
                    let mut holder = String::new();
                    let _ = file.read_to_string(&mut holder);
                    let holder = holder.trim();
                    return Err(Error::OutputLocked {
                        dir: dir.display().to_string(),
                        holder: if holder.is_empty() {
                            "a run that is just starting".into()
                        } else {
                            holder.lines().next().unwrap_or(holder).to_string()
                        },
                    });
                }
                Err(TryLockError::Error(e)) => return Err(io_error(&path)(e)),
            }
        }
        let me = format!(
            "pid {}, started {} UTC, swarmcover {}\n",
            std::process::id(),
            utc_now(),
            env!("CARGO_PKG_VERSION")
        );
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(me.as_bytes()))
            .map_err(io_error(&path))?;
        Ok(DirLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The current time as `YYYY-MM-DD HH:MM:SS` (UTC), without a date-time dependency.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Year, month, day of the `days`-th day after 1970-01-01 (proleptic Gregorian; H. Hinnant's
/// `civil_from_days`).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_from_days() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(19_723), (2024, 1, 1));
    }

    #[test]
    fn a_second_lock_fails_naming_the_holder() {
        let dir = std::env::temp_dir().join(format!("swarmcover-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = DirLock::acquire(&dir).unwrap();
        let e = DirLock::acquire(&dir).unwrap_err().to_string();
        assert!(e.contains(&dir.display().to_string()), "{e}");
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        drop(first);
        // Released with its holder: the directory can be locked again.
        let again = DirLock::acquire(&dir).unwrap();
        assert_eq!(again.path(), dir.join(LOCK_FILE));
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_lock_a_spawning_child_still_holds_for_a_moment_is_taken_when_it_lets_go() {
        let dir = std::env::temp_dir().join(format!("swarmcover-lock-fork-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = DirLock::acquire(&dir).unwrap();
        // What a fork leaves in the child until its exec: a copy of the locked descriptor.
        let child_copy = first._file.try_clone().unwrap();
        drop(first);
        let exec = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(60));
            drop(child_copy);
        });
        let again = DirLock::acquire(&dir).expect("the lock, once the copy closes");
        exec.join().unwrap();
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
