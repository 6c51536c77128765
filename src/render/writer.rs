//! Writing frames: PNG encoding on worker threads, atomic file names, optional video.
//!
//! [`FrameWriter`] numbers frames `DIR/frames/frame_00000.png`, `frame_00001.png`, ... in
//! push order. [`FrameWriter::push`] hands a picture to a bounded queue
//! ([`std::sync::mpsc::sync_channel`]) read by a few worker threads; when the queue is full
//! `push` blocks, so memory stays bounded at `queue + workers` pictures while the simulation
//! runs ahead of the encoder otherwise.
//!
//! Invariant: a file named `frame_NNNNN.png` is always a whole PNG. Each worker writes to
//! `.frame_NNNNN.png.tmp` in the same directory and renames it when it is complete
//! ([`crate::atomic_file`]), so a run stopped at any point, even killed, leaves only whole
//! PNGs under the final names (plus at most a few hidden `.tmp` files, which the next writer
//! on that directory removes). The video is written the same way: ffmpeg writes
//! `.run.mp4.tmp`, renamed to `run.mp4` once ffmpeg has succeeded.
//!
//! Encoding ([`encode_png`], `png_encode.rs`): 8-bit RGB (the CPU renderer's frames) or
//! RGBA (the GPU renderer's) as given, lossless, Paeth-filtered (Up for a row repeating the
//! one above) and deflated with fdeflate. A written picture's buffer goes back to a small
//! pool ([`FrameWriter::spare_buffer`]) for the next frame to be drawn into.

pub use super::png_encode::encode_png;
use crate::atomic_file::{temp_path, write_atomic};
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Folder of the PNG sequence inside a run's output directory.
pub const FRAMES_DIR: &str = "frames";
/// File name of the assembled video inside a run's output directory.
pub const VIDEO_FILE: &str = "run.mp4";
/// Frame rate of the assembled video.
pub const VIDEO_FPS: u32 = 25;

/// Path of frame `index` inside a frames folder.
pub fn frame_path(frames_dir: &Path, index: u64) -> PathBuf {
    frames_dir.join(format!("frame_{index:05}.png"))
}

/// A picture for the writer: the CPU renderer's RGB or the GPU renderer's RGBA.
#[derive(Clone, Debug, PartialEq)]
pub enum Picture {
    /// 8-bit RGB.
    Rgb(image::RgbImage),
    /// 8-bit RGBA.
    Rgba(image::RgbaImage),
}

impl Picture {
    /// Width and height in pixels.
    pub fn dimensions(&self) -> (u32, u32) {
        match self {
            Picture::Rgb(p) => p.dimensions(),
            Picture::Rgba(p) => p.dimensions(),
        }
    }

    /// The picture's bytes, e.g. to draw the next picture into.
    pub fn into_raw(self) -> Vec<u8> {
        match self {
            Picture::Rgb(p) => p.into_raw(),
            Picture::Rgba(p) => p.into_raw(),
        }
    }
}

impl From<image::RgbImage> for Picture {
    fn from(p: image::RgbImage) -> Picture {
        Picture::Rgb(p)
    }
}

impl From<image::RgbaImage> for Picture {
    fn from(p: image::RgbaImage) -> Picture {
        Picture::Rgba(p)
    }
}

struct Job {
    index: u64,
    picture: Picture,
}

/// Written pictures' buffers waiting to be drawn into again.
type Spares = Arc<Mutex<Vec<Vec<u8>>>>;

/// Encodes and writes frames in the background; see the module docs.
pub struct FrameWriter {
    dir: PathBuf,
    next: u64,
    tx: Option<SyncSender<Job>>,
    workers: Vec<JoinHandle<()>>,
    errors: Arc<Mutex<Vec<Error>>>,
    spares: Spares,
}

impl FrameWriter {
    /// A writer into `out_dir/frames` (created if needed; stale temporary files from an
    /// interrupted run are removed) with `workers` encoding threads (at least 1) and room for
    /// `queue` pictures waiting.
    pub fn new(out_dir: &Path, workers: usize, queue: usize) -> Result<FrameWriter> {
        let dir = out_dir.join(FRAMES_DIR);
        std::fs::create_dir_all(&dir).map_err(|e| io_error(&dir, e))?;
        for entry in std::fs::read_dir(&dir).map_err(|e| io_error(&dir, e))? {
            let path = entry.map_err(|e| io_error(&dir, e))?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name.starts_with(".frame_") && name.ends_with(".png.tmp") {
                std::fs::remove_file(&path).map_err(|e| io_error(&path, e))?;
            }
        }
        let (tx, rx) = sync_channel::<Job>(queue);
        let rx = Arc::new(Mutex::new(rx));
        let errors = Arc::new(Mutex::new(Vec::new()));
        let spares: Spares = Arc::new(Mutex::new(Vec::new()));
        // As many buffers as can be in flight: the queue, one per worker, one being drawn.
        let keep = queue + workers.max(1) + 1;
        let workers = (0..workers.max(1))
            .map(|_| {
                let (rx, errors, dir) = (rx.clone(), errors.clone(), dir.clone());
                let spares = spares.clone();
                std::thread::spawn(move || worker(&rx, &errors, &spares, keep, &dir))
            })
            .collect();
        Ok(FrameWriter {
            dir,
            next: 0,
            tx: Some(tx),
            workers,
            errors,
            spares,
        })
    }

    /// A writer with one worker per available core (at most 4) and a queue of 8 pictures.
    pub fn with_defaults(out_dir: &Path) -> Result<FrameWriter> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        FrameWriter::new(out_dir, cores.clamp(1, 4), 8)
    }

    /// The frames folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Frames pushed so far.
    pub fn pushed(&self) -> u64 {
        self.next
    }

    /// The bytes of a picture already written, to draw the next one into (e.g.
    /// [`super::CpuRenderer::render_rgb`]), or an empty `Vec` when none is spare yet.
    pub fn spare_buffer(&self) -> Vec<u8> {
        let mut spares = self.spares.lock().unwrap_or_else(|p| p.into_inner());
        spares.pop().unwrap_or_default()
    }

    /// Queues `picture` (an [`image::RgbImage`] or [`image::RgbaImage`]) as the next frame
    /// and returns the path it will have; blocks while the queue is full. Errors early if a
    /// previous frame failed to write.
    pub fn push(&mut self, picture: impl Into<Picture>) -> Result<PathBuf> {
        if let Some(e) = self.take_error() {
            return Err(e);
        }
        let index = self.next;
        let tx = self.tx.as_ref().expect("sender lives until finish");
        let picture = picture.into();
        tx.send(Job { index, picture })
            .map_err(|_| Error::Render("frame writer threads have stopped".into()))?;
        self.next += 1;
        Ok(frame_path(&self.dir, index))
    }

    /// Waits for every queued frame to be written; returns how many were pushed, or the
    /// first error any of them hit.
    pub fn finish(mut self) -> Result<u64> {
        self.join();
        match self.take_error() {
            Some(e) => Err(e),
            None => Ok(self.next),
        }
    }

    fn take_error(&self) -> Option<Error> {
        let mut errors = self.errors.lock().unwrap_or_else(|p| p.into_inner());
        (!errors.is_empty()).then(|| errors.remove(0))
    }

    fn join(&mut self) {
        self.tx = None;
        for w in self.workers.drain(..) {
            if w.join().is_err() {
                let mut errors = self.errors.lock().unwrap_or_else(|p| p.into_inner());
                errors.push(Error::Render("a frame writer thread panicked".into()));
            }
        }
    }
}

impl Drop for FrameWriter {
    /// Writes what is queued (so an early return still leaves whole frames) and joins.
    fn drop(&mut self) {
        self.join();
    }
}

fn worker(
    rx: &Mutex<Receiver<Job>>,
    errors: &Mutex<Vec<Error>>,
    spares: &Mutex<Vec<Vec<u8>>>,
    keep: usize,
    dir: &Path,
) {
    // The encoded PNG of each frame, reused: the file is then written in one call.
    let mut png = Vec::new();
    loop {
        let job = match rx.lock() {
            Ok(rx) => rx.recv(),
            Err(_) => return,
        };
        let Ok(job) = job else { return };
        if let Err(e) = write_frame(dir, job.index, &job.picture, &mut png) {
            errors.lock().unwrap_or_else(|p| p.into_inner()).push(e);
        }
        let mut spares = spares.lock().unwrap_or_else(|p| p.into_inner());
        if spares.len() < keep {
            spares.push(job.picture.into_raw());
        }
    }
}

/// Encodes `picture` into `png` (cleared first) and writes it as frame `index`: the whole
/// file in one `write` call (a frame is about 55 KB; streaming the encoder's chunks through
/// the file's 8 KiB buffer took three or four), under its temporary name until whole.
fn write_frame(dir: &Path, index: u64, picture: &Picture, png: &mut Vec<u8>) -> Result<()> {
    let dest = frame_path(dir, index);
    png.clear();
    encode_png(picture, &mut *png).map_err(|e| match e {
        Error::Render(m) => Error::Render(format!("{}: {m}", dest.display())),
        e => e,
    })?;
    write_atomic(&dest, png)
}

fn io_error(path: &Path, source: std::io::Error) -> Error {
    Error::Io {
        path: path.display().to_string(),
        source,
    }
}

/// `program` found in the directories of `path` (a `PATH`-style list), if any.
pub fn find_program(program: &str, path: Option<&std::ffi::OsStr>) -> Option<PathBuf> {
    let path = path?;
    std::env::split_paths(path)
        .map(|d| d.join(program))
        .find(|p| is_executable(p))
}

fn is_executable(p: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        p.metadata()
            .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    }
    #[cfg(not(unix))]
    {
        p.is_file() || p.with_extension("exe").is_file()
    }
}

/// What [`assemble_video`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VideoOutcome {
    /// The video was written here.
    Written(PathBuf),
    /// No video: the one-line reason, for the user (the PNG frames are unaffected).
    Skipped(String),
}

/// Assembles `out_dir/frames/frame_%05d.png` into `out_dir/run.mp4` (H.264, yuv420p,
/// [`VIDEO_FPS`] fps; odd sizes padded to even, as yuv420p needs) with the `ffmpeg` found on
/// `path` (normally `std::env::var_os("PATH")`). Without ffmpeg it returns
/// [`VideoOutcome::Skipped`] with a one-line message; an ffmpeg that fails is an error.
pub fn assemble_video(out_dir: &Path, path: Option<&std::ffi::OsStr>) -> Result<VideoOutcome> {
    let Some(ffmpeg) = find_program("ffmpeg", path) else {
        return Ok(VideoOutcome::Skipped(format!(
            "--video: ffmpeg is not on PATH, so no {VIDEO_FILE} was made; the PNG frames are in {}",
            out_dir.join(FRAMES_DIR).display()
        )));
    };
    let frames = out_dir.join(FRAMES_DIR);
    if !frame_path(&frames, 0).is_file() {
        return Ok(VideoOutcome::Skipped(format!(
            "--video: no frames in {}, so no {VIDEO_FILE} was made",
            frames.display()
        )));
    }
    let video = out_dir.join(VIDEO_FILE);
    let tmp = temp_path(&video);
    let output = Command::new(&ffmpeg)
        .args(["-y", "-loglevel", "error", "-framerate"])
        .arg(VIDEO_FPS.to_string())
        .arg("-i")
        .arg(frames.join("frame_%05d.png"))
        .args([
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-r",
        ])
        .arg(VIDEO_FPS.to_string())
        // The temporary name has no .mp4 extension for ffmpeg to go by.
        .args(["-f", "mp4"])
        .arg(&tmp)
        .output()
        .map_err(|e| io_error(&ffmpeg, e))?;
    if !output.status.success() {
        let _ = std::fs::remove_file(&tmp);
        let msg = String::from_utf8_lossy(&output.stderr);
        let line = msg.lines().last().unwrap_or("no message").trim();
        return Err(Error::Render(format!(
            "ffmpeg failed ({}) making {}: {line}",
            output.status,
            video.display()
        )));
    }
    if let Err(e) = std::fs::rename(&tmp, &video) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_error(&video, e));
    }
    Ok(VideoOutcome::Written(video))
}
