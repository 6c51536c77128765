//! The frame flags shared by the commands that run a simulation (`run`, `compare`):
//! `--frames-every K`, `--frame-size WxH`, `--no-frames`, `--video`, `--tint`, `--no-plots`.
//! Flatten [`FrameArgs`] into a command's arguments with `#[command(flatten)]`.

use crate::render::recorder::RecorderConfig;
use crate::render::MAX_FRAME_SIDE;
use crate::sim::outputs::FrameSettings;

/// A picture size in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameSize {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
}

/// Parses `WxH` (e.g. `800x600`) or `N` (square), 1 to [`MAX_FRAME_SIDE`] per side.
pub fn parse_frame_size(s: &str) -> std::result::Result<FrameSize, String> {
    let bad = || format!("expected WxH such as 800x600, got `{s}`");
    let (w, h) = match s.split_once(['x', 'X']) {
        Some((w, h)) => (
            w.trim().parse::<u32>().map_err(|_| bad())?,
            h.trim().parse::<u32>().map_err(|_| bad())?,
        ),
        None => {
            let n = s.trim().parse::<u32>().map_err(|_| bad())?;
            (n, n)
        }
    };
    if w == 0 || h == 0 || w > MAX_FRAME_SIDE || h > MAX_FRAME_SIDE {
        return Err(format!(
            "frame size {w}x{h}: each side must be 1 to {MAX_FRAME_SIDE} pixels"
        ));
    }
    Ok(FrameSize {
        width: w,
        height: h,
    })
}

/// Frame flags.
#[derive(Clone, Debug, PartialEq, clap::Args)]
pub struct FrameArgs {
    /// Draw a frame every K steps [default: 25 frames per simulated second].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..), allow_hyphen_values = true)]
    pub frames_every: Option<u64>,
    /// Frame size in pixels, WxH (any aspect; the world is fitted and centred).
    #[arg(long, value_name = "WxH", default_value = "800x800", value_parser = parse_frame_size, allow_hyphen_values = true)]
    pub frame_size: FrameSize,
    /// Write no frames (DIR/frames stays absent).
    #[arg(long, conflicts_with_all = ["frames_every", "video"])]
    pub no_frames: bool,
    /// Also assemble DIR/run.mp4 with ffmpeg (H.264, 25 fps) when ffmpeg is on PATH.
    #[arg(long)]
    pub video: bool,
    /// Tint each Voronoi cell faintly in its agent's colour.
    #[arg(long)]
    pub tint: bool,
    /// Draw no plots (DIR/plots stays absent): for sweeps of many runs, about 0.5 MB a run.
    #[arg(long)]
    pub no_plots: bool,
}

impl Default for FrameArgs {
    /// The same as no flags: frames at 25 per simulated second, 800 x 800.
    fn default() -> FrameArgs {
        FrameArgs {
            frames_every: None,
            frame_size: FrameSize {
                width: 800,
                height: 800,
            },
            no_frames: false,
            video: false,
            tint: false,
            no_plots: false,
        }
    }
}

impl FrameArgs {
    /// The library's frame settings, or `None` with `--no-frames`.
    pub fn settings(&self) -> Option<FrameSettings> {
        (!self.no_frames).then_some(FrameSettings {
            every: self.frames_every,
            width: self.frame_size.width,
            height: self.frame_size.height,
            tint: self.tint,
        })
    }

    /// The recorder settings for time step `dt` (s), or `None` with `--no-frames`.
    pub fn recorder_config(&self, dt: f64) -> Option<RecorderConfig> {
        self.settings().map(|s| s.recorder_config(dt))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        frames: FrameArgs,
    }

    fn parse(args: &[&str]) -> Result<FrameArgs, String> {
        Cmd::try_parse_from(std::iter::once("x").chain(args.iter().copied()))
            .map(|c| c.frames)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn defaults_and_flags() {
        let f = parse(&[]).unwrap();
        assert_eq!(f, FrameArgs::default());
        let c = f.recorder_config(0.01).unwrap();
        assert_eq!((c.options.width, c.options.height, c.every), (800, 800, 4));
        let f = parse(&["--frame-size", "640x360", "--frames-every", "10", "--tint"]).unwrap();
        let c = f.recorder_config(0.01).unwrap();
        assert_eq!((c.options.width, c.options.height, c.every), (640, 360, 10));
        assert!(c.options.tint);
        assert!(parse(&["--no-frames"])
            .unwrap()
            .recorder_config(0.01)
            .is_none());
    }

    #[test]
    fn bad_flags_are_refused() {
        for bad in [
            &["--frame-size", "0x10"][..],
            &["--frame-size", "wide"],
            &["--frame-size", "9000x10"],
            &["--frames-every", "0"],
            &["--no-frames", "--video"],
        ] {
            assert!(parse(bad).is_err(), "{bad:?} accepted");
        }
        let e = parse(&["--frame-size", "800by600"]).unwrap_err();
        assert!(e.contains("expected WxH"), "{e}");
    }
}
