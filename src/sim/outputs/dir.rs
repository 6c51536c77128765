//! The output guard: a directory made ready for a run, locked, with its manifest.
//!
//! [`RunDir::prepare`] for a run's own directory, in this order, before anything is written:
//! 1. create `DIR` if missing and take its lock ([`DirLock`]: a second run fails at once);
//! 2. with `force`, remove every file the directory's manifest records (and its temporary
//!    sibling), then the recorded folders that are left empty; nothing else is touched;
//! 3. refuse ([`Error::OutputExists`]) a directory that still holds anything besides the
//!    lock and manifest, unless `force`; with `force`, refuse
//!    ([`Error::OutputUnrecorded`]) only when a path the run is about to write holds a file
//!    that no manifest records, since writing it would replace someone's file. Every other
//!    file (`notes.txt`, `plots/mine/`, `frames/keep.txt` ...) stays and the run goes on.
//!
//! [`RunDir::prepare_shared`] is the same for a folder shared with other things (`compare`'s
//! top directory, which holds the per-controller runs): only the paths it claims count.
//! Dropping the [`RunDir`] releases the lock.

use super::lock::{DirLock, LOCK_FILE};
use super::manifest::{Manifest, RunState, MANIFEST_FILE};
use crate::atomic_file::{io_error, temp_path};
use crate::error::{Error, Result};
use crate::plots::{Figure, PLOTS_DIR};
use crate::render::{FRAMES_DIR, VIDEO_FILE};
use std::path::{Path, PathBuf};

/// The files a run writes at the top of its directory.
pub const RUN_FILES: [&str; 4] = ["metrics.csv", "summary.json", "scenario.toml", VIDEO_FILE];

/// A locked output directory; see the module docs.
#[derive(Debug)]
pub struct RunDir {
    path: PathBuf,
    _lock: DirLock,
    manifest: Manifest,
    /// What [`RunDir::prepare`] created (the directory, the lock file), so that a run
    /// refused before it writes anything leaves the file system as it found it.
    created: Created,
}

/// What opening a run directory created.
#[derive(Clone, Copy, Debug, Default)]
struct Created {
    dir: bool,
    lock: bool,
}

impl Created {
    /// Removes what was created (the lock file, then the directory when empty); best effort:
    /// the caller is already reporting an error.
    fn undo(self, dir: &Path) {
        if self.lock {
            let _ = std::fs::remove_file(dir.join(LOCK_FILE));
        }
        if self.dir {
            let _ = std::fs::remove_dir(dir);
        }
    }
}

/// Which paths of a directory a run claims.
enum Claim<'a> {
    /// A run's own directory: everything in it, and the run's output names in particular.
    Run,
    /// Only these relative paths.
    Paths(&'a [&'a str]),
}

impl RunDir {
    /// Makes `dir` ready for one run (see the module docs).
    pub fn prepare(dir: &Path, force: bool) -> Result<RunDir> {
        RunDir::open(dir, force, Claim::Run)
    }

    /// Makes `dir` ready for writing the relative paths `claimed` only (see the module docs).
    pub fn prepare_shared(dir: &Path, force: bool, claimed: &[&str]) -> Result<RunDir> {
        RunDir::open(dir, force, Claim::Paths(claimed))
    }

    fn open(dir: &Path, force: bool, claim: Claim) -> Result<RunDir> {
        let created = Created {
            dir: !dir.exists(),
            lock: !dir.join(LOCK_FILE).exists(),
        };
        std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        let lock = match DirLock::acquire(dir) {
            Ok(lock) => lock,
            Err(e) => {
                // Another run holds the lock: its files are not ours to remove.
                if !matches!(e, Error::OutputLocked { .. }) {
                    created.undo(dir);
                }
                return Err(e);
            }
        };
        if let Err(e) = RunDir::check(dir, force, claim) {
            drop(lock);
            created.undo(dir);
            return Err(e);
        }
        Ok(RunDir {
            path: dir.to_path_buf(),
            _lock: lock,
            manifest: Manifest::new(RunState::Running),
            created,
        })
    }

    /// Steps 2 and 3 of the module docs, under the lock.
    fn check(dir: &Path, force: bool, claim: Claim) -> Result<()> {
        let previous = if force { Manifest::read(dir)? } else { None };
        if let Some(m) = &previous {
            remove_recorded(dir, m)?;
        }
        let conflicts = match claim {
            Claim::Run if !force => entries(dir)?,
            Claim::Run => run_outputs_present(dir)?,
            Claim::Paths(paths) => paths
                .iter()
                .filter(|p| dir.join(p).symlink_metadata().is_ok())
                .map(|p| p.to_string())
                .collect(),
        };
        if !conflicts.is_empty() {
            let mut found = conflicts
                .iter()
                .take(4)
                .cloned()
                .collect::<Vec<_>>()
                .join(", ");
            if conflicts.len() > 4 {
                found.push_str(", ...");
            }
            let dir = dir.display().to_string();
            return Err(if force {
                Error::OutputUnrecorded { dir, found }
            } else {
                Error::OutputExists { dir, found }
            });
        }
        Ok(())
    }

    /// Gives the directory up before anything was written (the run was refused, e.g. its
    /// engine could not be built): releases the lock and removes what preparing created.
    pub fn abandon(self) {
        let (path, created) = (self.path.clone(), self.created);
        drop(self);
        created.undo(&path);
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The manifest as it stands (what is recorded so far).
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The manifest to change; [`RunDir::save`] writes it.
    pub fn manifest_mut(&mut self) -> &mut Manifest {
        &mut self.manifest
    }

    /// Writes the manifest with `state`.
    pub fn save(&mut self, state: RunState) -> Result<()> {
        self.manifest.state = state;
        self.manifest.write(&self.path)
    }
}

/// Entry names in `dir` besides the lock and the manifest, sorted.
fn entries(dir: &Path) -> Result<Vec<String>> {
    let mut found: Vec<String> = std::fs::read_dir(dir)
        .map_err(io_error(dir))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != LOCK_FILE && n != MANIFEST_FILE)
        .collect();
    found.sort();
    Ok(found)
}

/// The run's own output names that exist in `dir` (relative, sorted).
fn run_outputs_present(dir: &Path) -> Result<Vec<String>> {
    let mut found: Vec<String> = RUN_FILES
        .iter()
        .map(|f| f.to_string())
        .chain(
            Figure::ALL
                .iter()
                .map(|f| format!("{PLOTS_DIR}/{}", f.file_name())),
        )
        .filter(|p| dir.join(p).symlink_metadata().is_ok())
        .collect();
    let frames = dir.join(FRAMES_DIR);
    if frames.is_dir() && !is_symlink(&frames) {
        let mut names: Vec<String> = std::fs::read_dir(&frames)
            .map_err(io_error(&frames))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| is_frame_name(n))
            .map(|n| format!("{FRAMES_DIR}/{n}"))
            .collect();
        names.sort();
        found.extend(names);
    }
    Ok(found)
}

/// `frame_` + digits + `.png`: a name the frame writer may write.
fn is_frame_name(n: &str) -> bool {
    n.strip_prefix("frame_")
        .and_then(|r| r.strip_suffix(".png"))
        .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
}

fn is_symlink(p: &Path) -> bool {
    p.symlink_metadata()
        .is_ok_and(|m| m.file_type().is_symlink())
}

/// Removes what `m` records in `dir`: files and their temporary siblings, then the recorded
/// folders that are now empty. Never follows a symbolic link to a folder.
fn remove_recorded(dir: &Path, m: &Manifest) -> Result<()> {
    for rel in m.recorded() {
        let parent_linked = rel
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .is_some_and(|p| is_symlink(&dir.join(p)));
        if parent_linked {
            continue;
        }
        let path = dir.join(&rel);
        for p in [temp_path(&path), path] {
            match std::fs::symlink_metadata(&p) {
                Ok(meta) if !meta.is_dir() => std::fs::remove_file(&p).map_err(io_error(&p))?,
                _ => {}
            }
        }
    }
    for rel in m.recorded_dirs() {
        // Fails (and is left) when the folder holds anything else.
        let _ = std::fs::remove_dir(dir.join(rel));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_names() {
        assert!(is_frame_name("frame_00012.png"));
        assert!(is_frame_name("frame_123456.png"));
        for n in [
            "frame_.png",
            "frame_0001.png.tmp",
            ".frame_00001.png.tmp",
            "keep.txt",
        ] {
            assert!(!is_frame_name(n), "{n}");
        }
    }
}
