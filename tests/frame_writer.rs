//! The frame writer (whole PNGs only, write errors, video without ffmpeg), the recorder's
//! schedule, and `swarmcover plot`'s errors. Pixel checks of the renderers: tests/render.rs.

use glam::DVec2;
use std::path::{Path, PathBuf};
use swarmcover::render::{
    assemble_video, find_program, ColourScale, CpuRenderer, FrameWriter, RenderOptions,
    VideoOutcome,
};
use swarmcover::{Frame, Grid, World};

fn frame(w: f64, h: f64, gw: u32, gh: u32) -> Frame {
    Frame::new(
        World::new(0.0, 0.0, w, h).unwrap(),
        Grid::new(gw, gh).unwrap(),
    )
    .unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarmcover-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn list(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn test_picture(k: u32) -> image::RgbaImage {
    image::RgbaImage::from_fn(64, 48, |x, y| {
        image::Rgba([(x * 4) as u8, (y * 5) as u8, k as u8, 255])
    })
}

#[test]
fn frames_appear_only_as_whole_pngs() {
    let out = temp_dir("frames");
    let frames = out.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    // Debris of an interrupted run: a half-written temporary file.
    std::fs::write(frames.join(".frame_00003.png.tmp"), b"\x89PNG half").unwrap();

    // Watch the folder while frames are written: every final name must decode the moment
    // it appears.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watcher = {
        let (frames, stop) = (frames.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut checked = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                for name in list(&frames) {
                    if name.starts_with("frame_") {
                        image::open(frames.join(&name))
                            .unwrap_or_else(|e| panic!("{name} seen partial: {e}"));
                        checked += 1;
                    }
                }
            }
            checked
        })
    };
    let mut writer = FrameWriter::new(&out, 2, 2).unwrap();
    assert!(
        !frames.join(".frame_00003.png.tmp").exists(),
        "stale temp file kept"
    );
    for k in 0..12 {
        let p = writer.push(test_picture(k)).unwrap();
        assert!(p.ends_with(format!("frame_{k:05}.png")));
    }
    // Stop mid-way: drop the writer without finish(), as an early return would.
    drop(writer);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let checked = watcher.join().expect("a partial PNG was visible");
    println!("watcher decoded {checked} frame files while they were written");

    let names = list(&frames);
    let expected: Vec<String> = (0..12).map(|k| format!("frame_{k:05}.png")).collect();
    assert_eq!(names, expected, "only whole, final names remain");
    for (k, name) in names.iter().enumerate() {
        let img = image::open(frames.join(name)).unwrap().to_rgba8();
        assert_eq!(
            img,
            test_picture(k as u32),
            "{name} holds the wrong picture"
        );
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn finish_reports_write_errors() {
    let out = temp_dir("frames-error");
    let mut writer = FrameWriter::new(&out, 1, 1).unwrap();
    writer.push(test_picture(0)).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
    // Later frames cannot be written: push may already see the error, finish must.
    let _ = writer.push(test_picture(1));
    let _ = writer.push(test_picture(2));
    let e = writer.finish().unwrap_err().to_string();
    assert!(e.contains("frame_0000"), "{e}");
    assert!(!out.exists());
}

#[test]
fn video_without_ffmpeg_is_one_line() {
    let out = temp_dir("video");
    let empty = out.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    match assemble_video(&out, Some(empty.as_os_str())).unwrap() {
        VideoOutcome::Skipped(msg) => {
            assert!(msg.contains("ffmpeg") && !msg.contains('\n'), "{msg}");
            assert!(msg.contains("frames"), "{msg}");
        }
        VideoOutcome::Written(p) => panic!("wrote {} without ffmpeg", p.display()),
    }
    if find_program("ffmpeg", std::env::var_os("PATH").as_deref()).is_some() {
        let mut w = FrameWriter::new(&out, 1, 1).unwrap();
        for k in 0..5 {
            w.push(test_picture(k * 40)).unwrap();
        }
        w.finish().unwrap();
        let r = assemble_video(&out, std::env::var_os("PATH").as_deref()).unwrap();
        assert_eq!(r, VideoOutcome::Written(out.join("run.mp4")));
        assert!(std::fs::metadata(out.join("run.mp4")).unwrap().len() > 0);
    } else {
        println!("ffmpeg is not on PATH: only the no-ffmpeg path was tested");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn plot_command_errors_cleanly_on_a_missing_directory_and_bad_flags() {
    let missing = std::env::temp_dir().join("swarmcover-no-such-run-dir");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .arg("plot")
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "not one line: {err}");
    assert!(err.contains("no such directory"), "{err}");
    assert!(out.stdout.is_empty());

    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .args(["plot", "somewhere", "--triggers", "0,thirty"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--triggers"), "{err}");
}

#[test]
fn recorder_draws_every_k_steps_and_needs_labels() {
    use swarmcover::render::{Recorder, RecorderConfig, Renderer, StepCells};
    let host = |labels| StepCells::Host { labels, psi: None };
    let out = temp_dir("recorder");
    let fr = frame(8.0, 6.0, 8, 6);
    let density = swarmcover::Density::parse("ring:cx=4,cy=3,r=2,sigma2=0.3", &fr.world).unwrap();
    let config = RecorderConfig {
        options: RenderOptions::sized(64, 48),
        every: 2,
        trail_frames: 3,
    };
    let scale = ColourScale::for_density(&density, 1.0);
    assert!(scale.min == 0.0 && scale.max > 0.9, "{scale:?}");
    let mut rec = Recorder::new(
        &out,
        Renderer::Cpu(CpuRenderer::new()),
        fr,
        2,
        scale,
        config,
    )
    .unwrap();
    let labels: Vec<u32> = (0..48).map(|c| (c % 8 >= 4) as u32).collect();
    let targets = [DVec2::new(2.0, 3.0), DVec2::new(6.0, 3.0)];
    for step in 0..7u64 {
        let t = step as f64 * 0.1;
        let poses = [[1.0 + 0.1 * t, 2.0, 0.0], [7.0, 4.0 - 0.1 * t, 3.0]];
        let drawn = rec
            .record(step, t, &density, host(Some(&labels)), &poses, &targets)
            .unwrap();
        assert_eq!(drawn.is_some(), step % 2 == 0, "step {step}");
    }
    let poses = [[1.0, 2.0, 0.0], [7.0, 4.0, 3.0]];
    let e = rec
        .record(8, 0.8, &density, host(None), &poses, &targets)
        .unwrap_err()
        .to_string();
    assert!(e.contains("set_read_labels"), "{e}");
    assert_eq!(rec.finish().unwrap(), 4);
    let names = list(&out.join("frames"));
    assert_eq!(names.len(), 4, "{names:?}");
    for n in names {
        let img = image::open(out.join("frames").join(n)).unwrap();
        assert_eq!((img.width(), img.height()), (64, 48));
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// The recorder's path, frame by frame: the CPU renderer's RGB drawn into the buffers of
/// frames already written (one worker, a queue of one, so they come back and are reused at
/// other sizes), written as 8-bit RGB PNGs that decode to the RGBA reference drawing
/// (`CpuRenderer::render`) less its alpha, pixel for pixel.
#[test]
fn written_frames_decode_to_the_reference_drawing() {
    use swarmcover::render::{AgentView, Cells, Scene};
    let out = temp_dir("frames-exact");
    let fr = frame(10.0, 8.0, 40, 32);
    let centre = |k: usize, t: f64| {
        let a = k as f64 * 2.1 + t;
        DVec2::new(5.0 + 3.0 * a.cos(), 4.0 + 2.5 * a.sin())
    };
    let mut writer = FrameWriter::new(&out, 1, 1).unwrap();
    let mut renderer = CpuRenderer::new();
    let mut references = Vec::new();
    for f in 0..6 {
        let t = f as f64 * 0.3;
        let (mut density, mut labels) = (Vec::new(), Vec::new());
        for j in 0..fr.grid.height {
            for i in 0..fr.grid.width {
                let c = fr.cell_centre(i, j);
                density.push((0.05 + (-(c - centre(0, t)).length_squared()).exp()) as f32);
                let k = (0..3)
                    .min_by(|&a, &b| {
                        c.distance(centre(a, t))
                            .total_cmp(&c.distance(centre(b, t)))
                    })
                    .unwrap();
                labels.push(k as u32);
            }
        }
        let trails: Vec<Vec<DVec2>> = (0..3)
            .map(|k| {
                (0..8)
                    .map(|n| centre(k, t - 0.1 * (8 - n) as f64))
                    .collect()
            })
            .collect();
        let agents: Vec<AgentView> = (0..3)
            .map(|k| AgentView {
                x: centre(k, t).x,
                y: centre(k, t).y,
                phi: t + k as f64,
                target: Some(centre(k, t) * 0.9),
                trail: &trails[k],
            })
            .collect();
        // Sizes change so recycled buffers are both too long and too short.
        let (w, h) = [(200, 160), (120, 90), (260, 150)][f % 3];
        let scene = Scene {
            frame: fr,
            cells: Cells::Host {
                density: &density,
                labels: &labels,
            },
            agents: &agents,
            time: t,
            scale: ColourScale::of(&density),
            options: RenderOptions {
                tint: f % 2 == 1,
                ..RenderOptions::sized(w, h)
            },
        };
        references.push(image::DynamicImage::from(renderer.render(&scene).unwrap()).to_rgb8());
        let rgb = renderer.render_rgb(&scene, writer.spare_buffer()).unwrap();
        writer.push(rgb).unwrap();
    }
    assert_eq!(writer.finish().unwrap(), 6);
    for (k, want) in references.iter().enumerate() {
        let path = out.join("frames").join(format!("frame_{k:05}.png"));
        let img = image::open(&path).unwrap();
        assert_eq!(img.color(), image::ColorType::Rgb8, "{}", path.display());
        assert!(
            img.to_rgb8() == *want,
            "frame {k} differs from the reference drawing"
        );
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// `encode_png` round trips, RGB and RGBA, on pictures whose rows repeat the one above
/// (the frames' common case, filtered differently), repeat it but for one byte, or are
/// random; sizes down to one pixel wide or high, and one whose image data takes more than
/// one 64 KiB IDAT chunk.
#[test]
fn encoded_pngs_decode_to_their_pictures() {
    use swarmcover::render::{encode_png, Picture};
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    for (w, h) in [
        (1, 1),
        (1, 9),
        (9, 1),
        (2, 5),
        (33, 20),
        (200, 64),
        (400, 160),
    ] {
        for channels in [3usize, 4] {
            let row = w as usize * channels;
            let mut data: Vec<u8> = Vec::with_capacity(row * h as usize);
            for y in 0..h as usize {
                match next() % 4 {
                    // A repeat of the row above (or a random first row).
                    0 | 1 if y > 0 => data.extend_from_within((y - 1) * row..y * row),
                    2 if y > 0 => {
                        data.extend_from_within((y - 1) * row..y * row);
                        let i = y * row + next() as usize % row;
                        data[i] = data[i].wrapping_add(1);
                    }
                    _ => data.extend((0..row).map(|_| next() as u8)),
                }
            }
            let picture = if channels == 3 {
                Picture::Rgb(image::RgbImage::from_raw(w, h, data).unwrap())
            } else {
                Picture::Rgba(image::RgbaImage::from_raw(w, h, data).unwrap())
            };
            let mut png = Vec::new();
            encode_png(&picture, &mut png).unwrap();
            let decoded = image::load_from_memory(&png).unwrap();
            assert_eq!(usize::from(decoded.color().channel_count()), channels);
            let back = if channels == 3 {
                Picture::Rgb(decoded.to_rgb8())
            } else {
                Picture::Rgba(decoded.to_rgba8())
            };
            assert!(
                back == picture,
                "{w}x{h}, {channels} channels: decodes differently"
            );
        }
    }
}
