//! Property tests (proptest): random valid and invalid input at every entry point that
//! takes a user's numbers or text (the engine's integrate on the CPU, the `cells` command,
//! the density SPEC parser, the CSV reader and the scenario loader). Each answers with a
//! clear error or a result equal to the CPU reference, and never panics. Case counts keep
//! the whole file to a few seconds.

mod common;

use common::*;
use glam::DVec2;
use proptest::prelude::*;
use swarmcover::cli::positions_csv::read_positions;
use swarmcover::integrals::cpu;
use swarmcover::{Density, Error, Frame, Grid, Scenario, World};

/// Brute-force labels with the lower-index tie rule: the reference.
fn brute_labels(frame: &Frame, p: &[DVec2]) -> Vec<u32> {
    let w = frame.grid.width;
    (0..frame.grid.cells() as u32)
        .map(|c| {
            let q = frame.cell_centre(c % w, c / w);
            let mut best = (f64::INFINITY, 0u32);
            for (k, a) in p.iter().enumerate() {
                let d = (q - *a).length_squared();
                if d < best.0 {
                    best = (d, k as u32);
                }
            }
            best.1
        })
        .collect()
}

/// A world, a grid and agents in and around it, some snapped to cell centres or duplicated.
fn scene() -> impl Strategy<Value = (World, Grid, Vec<DVec2>)> {
    (
        -1e3..1e3f64,
        -1e3..1e3f64,
        0.01..1e3f64,
        0.01..1e3f64,
        1u32..40,
        1u32..40,
        prop::collection::vec((-0.5..1.5f64, -0.5..1.5f64, 0u8..4), 1..90),
    )
        .prop_map(|(x0, y0, w, h, gw, gh, raw)| {
            let world = World::new(x0, y0, x0 + w, y0 + h).unwrap();
            let grid = Grid::new(gw, gh).unwrap();
            let (dx, dy) = (w / gw as f64, h / gh as f64);
            let mut p: Vec<DVec2> = raw
                .iter()
                .map(|&(u, v, kind)| {
                    let q = DVec2::new(x0 + u * w, y0 + v * h);
                    match kind {
                        // Snapped to a cell centre: exact ties between symmetric agents.
                        0 => DVec2::new(
                            x0 + ((u * gw as f64).floor() + 0.5) * dx,
                            y0 + ((v * gh as f64).floor() + 0.5) * dy,
                        ),
                        _ => q,
                    }
                })
                .collect();
            // Duplicates of earlier agents.
            for k in 0..p.len() / 5 {
                let copy = p[k];
                p.push(copy);
            }
            (world, grid, p)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The engine's labels are the brute-force labels (ties to the lower index, up to the
    /// sweep's documented 1e-12 near-ties); masses and centroids equal the per-cell f64
    /// reference over those labels; every number is finite.
    #[test]
    fn integrate_equals_the_brute_force_reference(
        (world, grid, p) in scene(),
        value in prop_oneof![Just(0.0), (-300.0..300.0f64).prop_map(|e| 10f64.powf(e))],
        gauss in any::<bool>(),
    ) {
        let frame = Frame::new(world, grid).unwrap();
        let c = world.centre();
        let spec = if gauss {
            format!("gauss:cx={},cy={},sigma2={},w={value:e}", c.x, c.y, world.size() * world.size() * 0.01)
        } else {
            format!("uniform:value={value:e}")
        };
        let density = Density::parse(&spec, &world).unwrap();
        let mut engine = cpu_engine(world, grid);
        let stats = match engine.integrate(&density, 0.0, &p) {
            Ok(s) => s,
            Err(Error::InvalidDensity(m)) => {
                prop_assert!(m.contains("largest f64"), "{m}");
                return Ok(());
            }
            Err(e) => return Err(TestCaseError::fail(format!("{e}"))),
        };
        let labels = stats.labels.clone().unwrap();
        let want = brute_labels(&frame, &p);
        for (i, (&a, &b)) in labels.iter().zip(&want).enumerate() {
            if a != b {
                let q = frame.cell_centre(i as u32 % grid.width, i as u32 / grid.width);
                let (da, db) = ((q - p[a as usize]).length_squared(), (q - p[b as usize]).length_squared());
                prop_assert!((da - db).abs() <= 1e-12 * da.max(db), "cell {i}: {a} vs {b}");
            }
        }
        let resolved = density.at(0.0);
        let psi = resolved.sample_grid(&frame);
        let reference = cpu::integrate(&frame, &psi, &labels, &p, resolved.bound());
        for (k, (a, r)) in stats.agents.iter().zip(&reference).enumerate() {
            prop_assert!(a.mass.is_finite() && a.cost.is_finite() && a.centroid.is_finite(), "{a:?}");
            prop_assert_eq!((a.cells, a.empty), (r.cells, r.empty), "agent {}", k);
            prop_assert!(rel(a.mass, r.mass) < 1e-9, "agent {k}: {a:?} vs {r:?}");
            let d = frame.cell_size().max_element();
            prop_assert!((a.centroid - r.centroid).abs().max_element() <= 1e-7 * d, "agent {k}: {a:?} vs {r:?}");
            if a.empty {
                prop_assert_eq!(a.centroid, p[k]);
            }
        }
    }

    /// Any text at the SPEC parser: a density or an InvalidDensity / Image error; a parsed
    /// density integrates to finite numbers or is refused with a typed error.
    #[test]
    fn density_specs_parse_or_are_refused(spec in spec_text()) {
        let world = world10();
        match Density::parse(&spec, &world) {
            Ok(d) => {
                let mut e = cpu_engine(world, Grid::new(8, 8).unwrap());
                match e.integrate(&d, 1.0, &[DVec2::new(2.0, 3.0), DVec2::new(7.0, 7.0)]) {
                    Ok(s) => prop_assert!(s.agents.iter().all(|a| a.mass.is_finite() && a.cost.is_finite() && a.centroid.is_finite()), "{spec}: {s:?}"),
                    Err(Error::InvalidDensity(_)) => {}
                    Err(e) => return Err(TestCaseError::fail(format!("{spec}: {e}"))),
                }
            }
            Err(Error::InvalidDensity(_) | Error::Image { .. }) => {}
            Err(e) => return Err(TestCaseError::fail(format!("{spec}: unexpected {e}"))),
        }
    }

    /// Any bytes at the CSV reader: finite positions, or an Input / NoAgents error.
    #[test]
    fn csv_bytes_read_or_are_refused(bytes in prop::collection::vec(prop_oneof![
        Just(b'\n'), Just(b','), Just(b'"'), Just(b'-'), Just(b'.'), Just(b'e'), Just(b' '),
        Just(b'#'), b'0'..=b'9', any::<u8>()], 0..80)) {
        match read_positions(&bytes[..], "in") {
            Ok(p) => prop_assert!(!p.is_empty() && p.iter().all(|q| q.is_finite())),
            Err(Error::Input(m)) => prop_assert!(m.starts_with("in:"), "{m}"),
            Err(Error::NoAgents) => {}
            Err(e) => return Err(TestCaseError::fail(format!("{e}"))),
        }
    }

    /// Numbers written with random quoting and padding read back exactly.
    #[test]
    fn csv_numbers_read_back(rows in prop::collection::vec((any::<f64>(), any::<f64>(), 0u8..4), 1..20), header in any::<bool>()) {
        let rows: Vec<(f64, f64, u8)> = rows.into_iter().filter(|r| r.0.is_finite() && r.1.is_finite()).collect();
        prop_assume!(!rows.is_empty());
        let mut text = if header { "\"x\", y\n".to_string() } else { String::new() };
        for (x, y, style) in &rows {
            text += &match style {
                0 => format!("{x:?},{y:?}\n"),
                1 => format!("\"{x:?}\",\"{y:?}\"\n"),
                2 => format!("  {x:e} ,\t{y:e}\r\n"),
                _ => format!("\" {x:?} \", {y:?}\n"),
            };
        }
        let got = read_positions(text.as_bytes(), "in").unwrap();
        let want: Vec<DVec2> = rows.iter().map(|r| DVec2::new(r.0, r.1)).collect();
        prop_assert_eq!(got, want);
    }

    /// The paper preset with one value replaced by random text: a scenario that validates,
    /// or a Scenario / ScenarioFile error naming the key.
    #[test]
    fn scenario_values_load_or_are_refused(line in 0usize..60, value in scenario_value()) {
        let base = swarmcover::scenario::presets::preset("paper").unwrap().to_toml();
        let lines: Vec<&str> = base.lines().collect();
        let line = line % lines.len();
        let Some((key, _)) = lines[line].split_once(" = ") else { return Ok(()) };
        let text: String = lines.iter().enumerate().map(|(k, l)| if k == line { format!("{key} = {value}\n") } else { format!("{l}\n") }).collect();
        match Scenario::from_toml(&text, "prop.toml") {
            Ok(s) => {
                prop_assert!(s.validate().is_ok());
                prop_assert!(s.world().is_ok() && s.grid().is_ok());
            }
            Err(Error::Scenario { key: k, .. }) => prop_assert!(!k.is_empty()),
            Err(Error::ScenarioFile { reason, .. }) => prop_assert!(!reason.is_empty()),
            Err(Error::InvalidWorld(_) | Error::InvalidGrid(_) | Error::InvalidDensity(_)) => {}
            Err(e) => return Err(TestCaseError::fail(format!("{key} = {value}: {e}"))),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// The `cells` command on small random inputs: one CSV row per agent with the engine's
    /// numbers, or one line on stderr and nothing on stdout.
    #[test]
    fn cells_command_answers_or_refuses(
        (world, grid, p) in scene(),
        junk in prop::option::of("[a-z0-9,.\"-]{0,8}"),
    ) {
        use std::io::Write;
        let mut csv: String = p.iter().map(|q| format!("{:?},{:?}\n", q.x, q.y)).collect();
        if let Some(j) = &junk {
            csv += j;
            csv += "\n";
        }
        let w = format!("{:?},{:?},{:?},{:?}", world.x0, world.y0, world.x1, world.y1);
        let g = format!("{}x{}", grid.width, grid.height);
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_swarmcover"))
            .args(["cells", "--backend", "cpu", "--world", &w, "--grid", &g])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let _ = child.stdin.take().unwrap().write_all(csv.as_bytes());
        let out = child.wait_with_output().unwrap();
        let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        let parsed = read_positions(csv.as_bytes(), "stdin");
        match parsed {
            Ok(q) => {
                prop_assert!(out.status.success(), "{stderr}");
                let stats = cpu_engine(world, grid).integrate(&Density::uniform(1.0).unwrap(), 0.0, &q).unwrap();
                let rows: Vec<&str> = stdout.lines().skip(1).collect();
                prop_assert_eq!(rows.len(), q.len());
                for (row, a) in rows.iter().zip(&stats.agents) {
                    let f: Vec<f64> = row.split(',').map(|v| v.parse().unwrap()).collect();
                    prop_assert_eq!(f[1], a.mass);
                    prop_assert_eq!((f[2], f[3]), (a.centroid.x, a.centroid.y));
                }
            }
            Err(_) => {
                prop_assert!(!out.status.success());
                prop_assert!(stdout.is_empty());
                prop_assert_eq!(stderr.trim().lines().count(), 1, "{}", stderr);
            }
        }
    }
}

/// SPEC-like text: grammar pieces with random numbers (finite, huge, tiny, negative, NaN),
/// and plain random text.
fn spec_text() -> impl Strategy<Value = String> {
    let number = prop_oneof![
        -1e3..1e3f64,
        Just(0.0),
        Just(1e308),
        Just(1e-320),
        Just(-1.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
    ];
    let term = (0usize..4, prop::collection::vec(number, 8), any::<bool>()).prop_map(
        |(kind, v, window)| {
            let mut t = match kind {
                0 => format!("uniform:value={:e}", v[0]),
                1 => format!(
                    "ring:cx={:e},cy={:e},r={:e},sigma2={:e},peak={:e},floor={:e}",
                    v[0], v[1], v[2], v[3], v[4], v[5]
                ),
                2 => format!(
                    "gauss:cx={:e},cy={:e},sxx={:e},sxy={:e},syy={:e},w={:e}",
                    v[0], v[1], v[2], v[3], v[4], v[5]
                ),
                _ => format!(
                    "ring:cx=5,cy=5,r0={:e},r1={:e},t0={:e},T={:e},sigma2=0.1",
                    v[0], v[1], v[2], v[3]
                ),
            };
            if window {
                t += &format!(",from={:e},until={:e}", v[6], v[7]);
            }
            t
        },
    );
    prop_oneof![
        prop::collection::vec(term, 1..4).prop_map(|t| t.join(" + ")),
        "[a-z:=,+.0-9 -]{0,40}",
    ]
}

/// TOML values of every kind, valid and not.
fn scenario_value() -> impl Strategy<Value = String> {
    prop_oneof![
        (-1e6..1e6f64).prop_map(|v| format!("{v:?}")),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("1e308".to_string()),
        Just("\"text\"".to_string()),
        Just("[1.0, 2.0]".to_string()),
        Just("true".to_string()),
        Just("{ a = 1 }".to_string()),
        Just("[".to_string()),
        (0u64..100000).prop_map(|v| v.to_string()),
    ]
}

/// Random obstacle SPEC text: valid and broken terms of every kind, joined by `+`.
fn obstacle_spec_text() -> impl Strategy<Value = String> {
    let number = prop_oneof![
        -2.0..12.0f64,
        Just(0.0),
        Just(-1.0),
        Just(1e308),
        Just(f64::NAN),
        Just(f64::INFINITY),
    ];
    let term =
        (0usize..5, prop::collection::vec(number, 6), 0usize..6).prop_map(
            |(kind, v, n)| match kind {
                0 => format!(
                    "rect:x0={:e},y0={:e},x1={:e},y1={:e}",
                    v[0], v[1], v[2], v[3]
                ),
                1 => format!("disc:cx={:e},cy={:e},r={:e}", v[0], v[1], v[2]),
                2 => {
                    let xs: Vec<String> = v[..n].iter().map(|x| format!("{x:e}")).collect();
                    let ys: Vec<String> = v[6 - n..].iter().map(|y| format!("{y:e}")).collect();
                    format!("polygon:x={},y={}", xs.join(";"), ys.join(";"))
                }
                3 => format!("image:/nonexistent-{n}.png,threshold={:e}", v[0]),
                _ => format!("rect:x0={:e},y0=1,x1=2", v[0]),
            },
        );
    prop::collection::vec(term, 0..4).prop_map(|t| t.join(" + "))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Any obstacle SPEC: obstacles whose mask has a free cell and blocks exactly the cell
    /// centres some shape contains, or an InvalidObstacles error; never a panic.
    #[test]
    fn obstacle_specs_parse_or_are_refused(spec in obstacle_spec_text()) {
        use swarmcover::obstacles::Obstacles;
        let world = world10();
        let frame = Frame::new(world, Grid::new(16, 16).unwrap()).unwrap();
        match Obstacles::parse(&spec, &world).and_then(|o| o.rasterise(&frame).map(|m| (o, m))) {
            Ok((o, m)) => {
                prop_assert!(m.blocked_cells().iter().any(|b| !b), "{spec}");
                for c in 0..frame.grid.cells() as u32 {
                    let q = frame.cell_centre(c % 16, c / 16);
                    prop_assert_eq!(m.blocked_cells()[c as usize], o.contains(q), "{}", spec);
                }
            }
            Err(Error::InvalidObstacles(msg)) => prop_assert!(!msg.is_empty()),
            Err(e) => return Err(TestCaseError::fail(format!("{spec}: unexpected {e}"))),
        }
    }
}
