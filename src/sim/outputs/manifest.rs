//! The manifest: which files in an output directory a run wrote.
//!
//! `DIR/.swarmcover-manifest.json` lists, relative to `DIR` and `/`-separated, the files
//! and folders the run made, plus how many frames (`frames/frame_00000.png` onwards). It is
//! written (atomically) twice: when the run starts, with everything it may write
//! (`state: "running"`), so that even a killed run's files are known; and when it ends, with
//! what it did write (`complete`, `interrupted` or `failed`). `--force` removes only what a
//! manifest lists ([`Manifest::recorded`]), each file's temporary sibling included; every
//! other file stays.

use crate::atomic_file::write_atomic;
use crate::error::{Error, Result};
use crate::render::{frame_path, FRAMES_DIR};
use std::path::{Component, Path, PathBuf};

/// Name of the manifest inside an output directory.
pub const MANIFEST_FILE: &str = ".swarmcover-manifest.json";

/// How the run that wrote a manifest ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    /// Still running, or killed without a chance to say so: the lists are what it planned.
    Running,
    /// Ran to the end.
    Complete,
    /// Stopped by a signal; everything for the part that ran was written.
    Interrupted,
    /// Stopped by an error.
    Failed,
}

/// What `.swarmcover-manifest.json` holds; see the module docs.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// The version of swarmcover that wrote it.
    pub swarmcover: String,
    /// How the run ended.
    pub state: RunState,
    /// Files, relative to the directory.
    pub files: Vec<String>,
    /// Folders the run created (removed by `--force` only when they end up empty).
    pub dirs: Vec<String>,
    /// Frames `frames/frame_00000.png` .. `frame_{frames - 1}`.
    pub frames: u64,
}

impl Manifest {
    /// An empty manifest in state `state`.
    pub fn new(state: RunState) -> Manifest {
        Manifest {
            swarmcover: env!("CARGO_PKG_VERSION").to_string(),
            state,
            files: Vec::new(),
            dirs: Vec::new(),
            frames: 0,
        }
    }

    /// The manifest in `dir`, `None` if there is none; a manifest that cannot be read is an
    /// error naming it (nothing would be safe to remove).
    pub fn read(dir: &Path) -> Result<Option<Manifest>> {
        let path = dir.join(MANIFEST_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(crate::atomic_file::io_error(&path)(e)),
        };
        let bad = |why: String| {
            Error::Input(format!(
                "{}: {why}; --force removes only the files a readable manifest lists, so \
                 remove the run's files (and this manifest) by hand",
                path.display()
            ))
        };
        let m: Manifest = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if let Some(p) = m
            .files
            .iter()
            .chain(&m.dirs)
            .find(|p| relative(p).is_none())
        {
            return Err(bad(format!("`{p}` is not a path inside the directory")));
        }
        Ok(Some(m))
    }

    /// Writes the manifest into `dir` (atomically).
    pub fn write(&self, dir: &Path) -> Result<()> {
        let json = serde_json::to_string_pretty(self).expect("a manifest always serialises");
        write_atomic(&dir.join(MANIFEST_FILE), (json + "\n").as_bytes())
    }

    /// Records `file` (relative, `/`-separated) once.
    pub fn add_file(&mut self, file: &str) {
        if !self.files.iter().any(|f| f == file) {
            self.files.push(file.to_string());
        }
    }

    /// Records the folder `dir` once.
    pub fn add_dir(&mut self, dir: &str) {
        if !self.dirs.iter().any(|d| d == dir) {
            self.dirs.push(dir.to_string());
        }
    }

    /// Every recorded file as a path relative to the directory (frames included), in the
    /// order to remove them.
    pub fn recorded(&self) -> Vec<PathBuf> {
        let frames = Path::new(FRAMES_DIR);
        self.files
            .iter()
            .filter_map(|f| relative(f))
            .chain((0..self.frames).map(|i| frame_path(frames, i)))
            .collect()
    }

    /// The recorded folders, deepest first.
    pub fn recorded_dirs(&self) -> Vec<PathBuf> {
        let mut dirs: Vec<PathBuf> = self.dirs.iter().filter_map(|d| relative(d)).collect();
        dirs.sort_by_key(|d| std::cmp::Reverse(d.components().count()));
        dirs
    }
}

/// `p` as a relative path made only of plain names (no `..`, no root, no `.`), else `None`:
/// a manifest can never make `--force` reach outside its directory.
fn relative(p: &str) -> Option<PathBuf> {
    let path = Path::new(p);
    let plain = !p.is_empty() && path.components().all(|c| matches!(c, Component::Normal(_)));
    plain.then(|| path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_relative_paths_are_recorded() {
        assert!(relative("plots/distance_errors.png").is_some());
        for bad in ["", "/etc/passwd", "../x", "plots/../../x", "./x"] {
            assert!(relative(bad).is_none(), "{bad}");
        }
        let dir = std::env::temp_dir().join(format!("swarmcover-manifest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut m = Manifest::new(RunState::Complete);
        m.add_file("../outside.txt");
        m.write(&dir).unwrap();
        let e = Manifest::read(&dir).unwrap_err().to_string();
        assert!(
            e.contains("outside.txt") && e.contains(MANIFEST_FILE),
            "{e}"
        );
        std::fs::write(dir.join(MANIFEST_FILE), "{ not json").unwrap();
        assert!(Manifest::read(&dir).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(Manifest::read(&dir).unwrap(), None);
    }

    #[test]
    fn frames_are_listed_by_count() {
        let mut m = Manifest::new(RunState::Running);
        m.add_file("metrics.csv");
        m.add_file("metrics.csv");
        m.frames = 2;
        assert_eq!(
            m.recorded(),
            [
                PathBuf::from("metrics.csv"),
                PathBuf::from("frames/frame_00000.png"),
                PathBuf::from("frames/frame_00001.png")
            ]
        );
    }
}
