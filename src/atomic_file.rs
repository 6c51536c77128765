//! Output files that are whole under their final name or absent.
//!
//! [`AtomicFile`] writes `DIR/.NAME.tmp` ([`temp_path`]) and renames it to `DIR/NAME` in
//! [`AtomicFile::commit`]. A rename within one directory is atomic, so whoever looks at the
//! final name, at any moment, also after a crash, a full disk or a kill, sees no file, the
//! previous one, or the whole new one; never a half-written one. A write that fails poisons
//! the file: [`AtomicFile::commit`] then refuses and removes the temporary file, and so does
//! dropping an uncommitted file. Every file a run writes (metrics, summary, scenario,
//! manifest, frames, plots, video) goes through here or through the same naming.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The temporary sibling of `path`: `.NAME.tmp` in the same directory (hidden, so listings
/// and globs for the final names never see it).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.tmp"))
}

/// An `Error::Io` naming `path`.
pub fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.display().to_string(),
        source,
    }
}

/// A file being written under its temporary name; see the module docs.
#[derive(Debug)]
pub struct AtomicFile {
    dest: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
    poisoned: bool,
}

impl AtomicFile {
    /// Starts writing `path` (its folder must exist): creates or truncates its temporary file.
    pub fn create(path: &Path) -> Result<AtomicFile> {
        let tmp = temp_path(path);
        let file = File::create(&tmp).map_err(io_error(&tmp))?;
        Ok(AtomicFile {
            dest: path.to_path_buf(),
            tmp,
            out: Some(BufWriter::new(file)),
            poisoned: false,
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.dest
    }

    /// Whether a write has failed (the file can then only be discarded).
    pub fn is_poisoned(&self) -> bool {
        self.poisoned
    }

    /// Flushes and renames the file to its final name. A poisoned file, or one whose flush
    /// fails, is removed instead and the error returned: the final name is then untouched.
    pub fn commit(mut self) -> Result<()> {
        let out = self.out.take().expect("present until commit or drop");
        if self.poisoned {
            drop(out);
            let _ = std::fs::remove_file(&self.tmp);
            return Err(Error::Io {
                path: self.dest.display().to_string(),
                source: std::io::Error::other("an earlier write failed; the file was discarded"),
            });
        }
        let result = out
            .into_inner()
            .map_err(|e| e.into_error())
            .map_err(io_error(&self.tmp))
            .map(drop)
            .and_then(|()| std::fs::rename(&self.tmp, &self.dest).map_err(io_error(&self.dest)));
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        result
    }

    fn out(&mut self) -> &mut BufWriter<File> {
        self.out.as_mut().expect("present until commit or drop")
    }

    fn watch<T>(&mut self, r: std::io::Result<T>) -> std::io::Result<T> {
        if r.is_err() {
            self.poisoned = true;
        }
        r
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let r = self.out().write(buf);
        self.watch(r)
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        let r = self.out().write_all(buf);
        self.watch(r)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let r = self.out().flush();
        self.watch(r)
    }
}

impl Seek for AtomicFile {
    /// Seeking is part of some encoders' writing (PNG through `image`).
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        let r = self.out().seek(pos);
        self.watch(r)
    }
}

impl Drop for AtomicFile {
    /// An uncommitted file leaves nothing behind.
    fn drop(&mut self) {
        if let Some(out) = self.out.take() {
            drop(out);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` through an [`AtomicFile`].
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(io_error(path))?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("swarmcover-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn the_final_name_appears_only_on_commit() {
        let d = dir("commit");
        let p = d.join("metrics.csv");
        std::fs::write(&p, "old\n").unwrap();
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"new,").unwrap();
        f.flush().unwrap();
        // While writing, the final name still holds the previous whole file.
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old\n");
        assert_eq!(names(&d), [".metrics.csv.tmp", "metrics.csv"]);
        f.write_all(b"row\n").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new,row\n");
        assert_eq!(names(&d), ["metrics.csv"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn dropped_or_poisoned_files_leave_nothing() {
        let d = dir("drop");
        let p = d.join("summary.json");
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"{").unwrap();
        drop(f);
        assert!(names(&d).is_empty());

        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"{").unwrap();
        // A failed write (simulated: the flag a real failure sets) makes commit refuse.
        f.poisoned = true;
        assert!(f.commit().unwrap_err().to_string().contains("summary.json"));
        assert!(names(&d).is_empty());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn temp_names_are_hidden_siblings() {
        assert_eq!(
            temp_path(Path::new("out/frames/frame_00001.png")),
            Path::new("out/frames/.frame_00001.png.tmp")
        );
    }
}
