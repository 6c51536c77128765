//! `run.mcap` end to end: a run writes it through the run outputs, the `mcap` crate reads it
//! back with the expected schemas, channels and message counts, and the decoded CDR
//! messages equal `metrics.csv`, the density and the nearest-agent cells at the same
//! times; a stopped run leaves a whole file; `--force` removes it; `--mcap` and the
//! scenario key turn it on.

#[path = "common/cli.rs"]
mod cli;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use swarmcover::sim::outputs::{self, RunHooks, RunOptions};
use swarmcover::world::Frame;
use swarmcover::{Backend, Scenario};

fn tempdir(name: &str) -> PathBuf {
    cli::tempdir("mcap", name)
}

/// The paper's scenario on a 32 x 32 grid for `duration` s (steps of 0.01 s).
fn small(duration: f64, record_every: u64) -> Scenario {
    cli::small_paper(duration, Some(record_every))
}

fn options(out: &Path) -> RunOptions {
    RunOptions {
        backend: Backend::Cpu,
        out: Some(out.to_path_buf()),
        mcap: true,
        ..Default::default()
    }
}

/// A little-endian CDR reader for the test's own decoding (alignment from after the
/// 4-byte encapsulation header).
struct Cdr<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Cdr<'a> {
    fn new(buf: &'a [u8]) -> Cdr<'a> {
        assert_eq!(buf[..4], [0, 1, 0, 0], "CDR_LE encapsulation");
        Cdr { buf, at: 4 }
    }
    fn take(&mut self, n: usize) -> &'a [u8] {
        let off = self.at - 4;
        self.at += (n - off % n) % n;
        let s = &self.buf[self.at..self.at + n];
        self.at += n;
        s
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take(4).try_into().unwrap())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take(8).try_into().unwrap())
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        let s = &self.buf[self.at..self.at + n];
        self.at += n;
        assert_eq!(s[n - 1], 0, "NUL-terminated");
        String::from_utf8(s[..n - 1].to_vec()).unwrap()
    }
    /// `std_msgs/Header`: the stamp in ns; the frame must be `world`.
    fn header(&mut self) -> u64 {
        let ns = self.i32() as u64 * 1_000_000_000 + self.u32() as u64;
        assert_eq!(self.string(), "world");
        ns
    }
    /// `geometry_msgs/Pose` as (x, y, z, qx, qy, qz, qw).
    fn pose(&mut self) -> [f64; 7] {
        std::array::from_fn(|_| self.f64())
    }
    fn done(&self) {
        assert_eq!(self.at, self.buf.len(), "no trailing bytes");
    }
}

/// Per topic: (stamp, payload) in file order.
type Topics = BTreeMap<String, Vec<(u64, Vec<u8>)>>;

/// Reads `path` whole with the `mcap` crate: checks the summary, the schemas and the
/// channel encodings, and returns every message by topic.
fn read_mcap(path: &Path) -> Topics {
    let bytes = std::fs::read(path).unwrap();
    // The header record right after the magic: opcode 1, then the profile string.
    assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");
    assert_eq!(bytes[8], 0x01);
    assert_eq!(&bytes[17..21], 4u32.to_le_bytes());
    assert_eq!(&bytes[21..25], b"ros2");
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let stats = summary.stats.as_ref().expect("statistics");
    let mut topics = Topics::new();
    let expected_types = [
        ("/swarm/poses", "geometry_msgs/msg/PoseArray"),
        ("/swarm/targets", "geometry_msgs/msg/PoseArray"),
        ("/swarm/metrics", "std_msgs/msg/String"),
        ("/swarm/density", "nav_msgs/msg/OccupancyGrid"),
        ("/swarm/cells", "nav_msgs/msg/OccupancyGrid"),
    ];
    assert_eq!(summary.channels.len(), expected_types.len());
    for (topic, ty) in expected_types {
        let channel = summary
            .channels
            .values()
            .find(|c| c.topic == topic)
            .unwrap_or_else(|| panic!("{topic} missing"));
        assert_eq!(channel.message_encoding, "cdr");
        assert!(channel.metadata.contains_key("offered_qos_profiles"));
        let schema = channel.schema.as_ref().unwrap();
        assert_eq!(schema.name, ty);
        assert_eq!(schema.encoding, "ros2msg");
        topics.insert(topic.to_string(), Vec::new());
    }
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.log_time, m.publish_time);
        topics
            .get_mut(&m.channel.topic)
            .unwrap()
            .push((m.log_time, m.data.into_owned()));
    }
    let total: usize = topics.values().map(Vec::len).sum();
    assert_eq!(stats.message_count, total as u64);
    for (id, count) in &stats.channel_message_counts {
        let topic = &summary.channels[id].topic;
        assert_eq!(*count, topics[topic].len() as u64, "{topic}");
    }
    topics
}

/// `metrics.csv` as rows of named values.
fn metrics(dir: &Path) -> Vec<BTreeMap<String, f64>> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(h, v)| (h.to_string(), v.parse().unwrap()))
                .collect()
        })
        .collect()
}

/// (stamp, poses) of a PoseArray.
fn pose_array(data: &[u8]) -> (u64, Vec<[f64; 7]>) {
    let mut r = Cdr::new(data);
    let ns = r.header();
    let n = r.u32() as usize;
    let poses = (0..n).map(|_| r.pose()).collect();
    r.done();
    (ns, poses)
}

/// (stamp, width, height, resolution, origin, data) of an OccupancyGrid.
fn occupancy_grid(data: &[u8]) -> (u64, u32, u32, f32, [f64; 7], Vec<i8>) {
    let mut r = Cdr::new(data);
    let ns = r.header();
    let load = r.i32() as u64 * 1_000_000_000 + r.u32() as u64;
    assert_eq!(load, ns);
    let resolution = r.f32();
    let (w, h) = (r.u32(), r.u32());
    let origin = r.pose();
    let n = r.u32() as usize;
    let cells = r.buf[r.at..r.at + n].iter().map(|&b| b as i8).collect();
    r.at += n;
    r.done();
    (ns, w, h, resolution, origin, cells)
}

fn nanos(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

#[test]
fn a_run_writes_every_channel_and_the_messages_equal_the_run() {
    let out = tempdir("roundtrip").join("run");
    // 60 steps; metrics every 2 steps (30 rows), frames every 4 (the default 25 per s).
    let scenario = small(0.6, 2);
    let outcome = outputs::run(scenario.clone(), &options(&out), &mut outputs::NoHooks).unwrap();
    assert!(!outcome.summary.interrupted);
    let topics = read_mcap(&out.join("run.mcap"));
    let rows = metrics(&out);
    assert_eq!(rows.len(), 30);
    for topic in ["/swarm/poses", "/swarm/targets", "/swarm/metrics"] {
        assert_eq!(topics[topic].len(), rows.len(), "{topic}");
    }
    assert_eq!(topics["/swarm/density"].len(), 15);
    assert_eq!(topics["/swarm/cells"].len(), 15);

    let n = scenario.agents.count;
    for (row, (stamp, data)) in rows.iter().zip(&topics["/swarm/poses"]) {
        let (ns, poses) = pose_array(data);
        assert_eq!(ns, *stamp);
        assert_eq!(ns, nanos(row["t"]));
        assert_eq!(poses.len(), n);
        for (k, p) in poses.iter().enumerate() {
            assert_eq!(
                [p[0], p[1], p[2]],
                [row[&format!("x_{k}")], row[&format!("y_{k}")], 0.0]
            );
            assert_eq!([p[3], p[4]], [0.0, 0.0]);
            let yaw = 2.0 * p[5].atan2(p[6]);
            let phi = row[&format!("phi_{k}")];
            let diff = (yaw - phi + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(diff.abs() < 1e-12, "agent {k}: yaw {yaw} vs phi {phi}");
            assert!((p[5] * p[5] + p[6] * p[6] - 1.0).abs() < 1e-12);
        }
    }
    // serde_json's default float parser may be off by one unit in the last place (the file
    // holds the shortest round-trip text; Python's json reads it exactly).
    let same = |json: &serde_json::Value, csv: f64| {
        let v = json.as_f64().unwrap();
        assert!(v.to_bits().abs_diff(csv.to_bits()) <= 1, "{v} vs {csv}");
    };
    for (row, (_, data)) in rows.iter().zip(&topics["/swarm/metrics"]) {
        let mut r = Cdr::new(data);
        let json: serde_json::Value = serde_json::from_str(&r.string()).unwrap();
        r.done();
        same(&json["t"], row["t"]);
        same(&json["J"], row["J"]);
        same(&json["mass_total"], row["mass_total"]);
        same(&json["consensus_error"], row["consensus_error"]);
        for k in 0..n {
            same(&json["e"][k], row[&format!("e_{k}")]);
            same(&json["psi"][k], row[&format!("psi_{k}")]);
            same(&json["aerr"][k], row[&format!("aerr_{k}")]);
        }
    }
    for (_, data) in &topics["/swarm/targets"] {
        let (_, targets) = pose_array(data);
        assert_eq!(targets.len(), n);
        for c in &targets {
            assert_eq!(c[2..], [0.0, 0.0, 0.0, 0.0, 1.0], "identity orientation");
            assert!((0.0..=10.0).contains(&c[0]) && (0.0..=10.0).contains(&c[1]));
        }
    }

    // The grids: placed on the world, the density scaled to its maximum at that time, the
    // cells the nearest agent of each cell centre (poses from the same step).
    let frame = Frame::new(scenario.world().unwrap(), scenario.grid().unwrap()).unwrap();
    let density = scenario.density().unwrap();
    let poses_at: BTreeMap<u64, Vec<[f64; 7]>> = topics["/swarm/poses"]
        .iter()
        .map(|(_, d)| pose_array(d))
        .collect();
    for ((_, d), (_, c)) in topics["/swarm/density"].iter().zip(&topics["/swarm/cells"]) {
        let (ns, w, h, res, origin, levels) = occupancy_grid(d);
        assert_eq!((w, h, res), (32, 32, 10.0 / 32.0));
        assert_eq!(origin, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let psi = density.at(ns as f64 * 1e-9).sample_grid(&frame);
        let max = psi.iter().copied().fold(0.0, f64::max);
        let expected: Vec<i8> = psi
            .iter()
            .map(|p| (100.0 * p / max).round() as i8)
            .collect();
        assert_eq!(levels, expected);

        let (cns, cw, ch, _, _, cells) = occupancy_grid(c);
        assert_eq!((cns, cw, ch), (ns, 32, 32));
        let poses = &poses_at[&ns];
        let mut owners = std::collections::BTreeSet::new();
        for j in 0..32 {
            for i in 0..32 {
                let p = frame.cell_centre(i, j);
                let d2: Vec<f64> = poses
                    .iter()
                    .map(|q| (q[0] - p.x).powi(2) + (q[1] - p.y).powi(2))
                    .collect();
                let best = (0..n).min_by(|&a, &b| d2[a].total_cmp(&d2[b])).unwrap();
                let level = cells[(j * 32 + i) as usize];
                owners.insert(level);
                let tie = (0..n).any(|k| k != best && (d2[k] - d2[best]).abs() < 1e-9);
                if !tie {
                    assert_eq!(
                        level,
                        (100 * best / (n - 1)) as i8,
                        "cell ({i}, {j}) at {ns} ns"
                    );
                }
            }
        }
        assert_eq!(owners.len(), n, "every agent owns a cell");
    }
    std::fs::remove_dir_all(out.parent().unwrap()).unwrap();
}

/// Stops the run before step `at`.
struct StopAt(u64, u64);

impl RunHooks for StopAt {
    fn progress(&mut self, done: u64, _total: u64) {
        self.1 = done;
    }
    fn stop_requested(&mut self) -> bool {
        self.1 >= self.0
    }
}

fn manifest_files(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join(".swarmcover-manifest.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect()
}

#[test]
fn a_stopped_run_leaves_a_whole_file_of_the_part_that_ran_and_force_removes_it() {
    let root = tempdir("stopped");
    let out = root.join("run");
    let outcome = outputs::run(small(1.0, 1), &options(&out), &mut StopAt(37, 0)).unwrap();
    assert!(outcome.summary.interrupted);
    let topics = read_mcap(&out.join("run.mcap"));
    let rows = metrics(&out);
    assert_eq!(rows.len(), 37);
    assert_eq!(topics["/swarm/poses"].len(), 37);
    // Frames every 4 steps: steps 0, 4, ..., 36.
    assert_eq!(topics["/swarm/cells"].len(), 10);
    let last = topics["/swarm/poses"].last().unwrap().0;
    assert_eq!(last, nanos(rows.last().unwrap()["t"]));
    assert!(manifest_files(&out).contains(&"run.mcap".to_string()));
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");

    // Rerun with --force and no MCAP: the recorded run.mcap goes.
    let mut again = options(&out);
    again.mcap = false;
    again.force = true;
    outputs::run(small(0.1, 1), &again, &mut outputs::NoHooks).unwrap();
    assert!(!out.join("run.mcap").exists());
    assert!(!manifest_files(&out).contains(&"run.mcap".to_string()));

    // A run.mcap nobody recorded is not overwritten by a forced run that writes one.
    std::fs::write(out.join("run.mcap"), b"mine").unwrap();
    let err = outputs::run(
        small(0.1, 1),
        &options(&out).with_force(),
        &mut outputs::NoHooks,
    )
    .unwrap_err();
    assert!(err.to_string().contains("run.mcap"), "{err}");
    assert_eq!(std::fs::read(out.join("run.mcap")).unwrap(), b"mine");
    std::fs::remove_dir_all(&root).unwrap();
}

trait WithForce {
    fn with_force(self) -> Self;
}

impl WithForce for RunOptions {
    fn with_force(mut self) -> RunOptions {
        self.force = true;
        self
    }
}

#[test]
fn the_cli_flag_and_the_scenario_key_turn_it_on() {
    let root = tempdir("cli");
    let run = |out: &Path, extra: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_swarmcover"))
            .args([
                "run",
                "--preset",
                "paper",
                "--grid",
                "32",
                "--duration",
                "0.2",
            ])
            .args(["--backend", "cpu", "--no-frames", "--quiet", "--out"])
            .arg(out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let flag = root.join("flag");
    run(&flag, &["--mcap"]);
    assert_eq!(read_mcap(&flag.join("run.mcap"))["/swarm/poses"].len(), 20);
    // Without the flag or the key: no file.
    let plain = root.join("plain");
    run(&plain, &[]);
    assert!(!plain.join("run.mcap").exists());
    // `mcap = true` under [output]; the scenario.toml written keeps the key.
    let mut s = small(0.2, 1);
    s.output.mcap = true;
    let toml_path = root.join("with-mcap.toml");
    std::fs::write(&toml_path, s.to_toml()).unwrap();
    let keyed = root.join("keyed");
    let o = Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .arg("run")
        .arg(&toml_path)
        .args(["--backend", "cpu", "--no-frames", "--quiet", "--out"])
        .arg(&keyed)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read_mcap(&keyed.join("run.mcap"))["/swarm/cells"].len(), 5);
    let written = Scenario::load(&keyed.join("scenario.toml")).unwrap();
    assert!(written.output.mcap);
    std::fs::remove_dir_all(&root).unwrap();
}
