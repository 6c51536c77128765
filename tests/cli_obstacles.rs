//! `swarmcover cells` with `--obstacles`, `--range` and `--label-grid`, through the binary:
//! the label file is the library's label grid (row 0 at y0, -1 for blocked and unowned
//! cells), written whole; bad specs and the GPU backend get one-line errors and no file.

#[path = "common/cli.rs"]
mod cli;

use std::process::Output;
use swarmcover::labels::NO_LABEL;
use swarmcover::obstacles::Obstacles;
use swarmcover::{Backend, Density, Engine, EngineConfig, Grid, World};

fn cells(args: &[&str], stdin: &str) -> Output {
    cli::run_with_stdin(&[&["cells"], args].concat(), stdin, &[])
}

const WALL: &str = "rect:x0=4.6,y0=0,x1=5.4,y1=7 + disc:cx=2,cy=8,r=1";

#[test]
fn label_grid_file_equals_the_library_grid() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("labels.csv");
    let out = cells(
        &[
            "--grid",
            "24x16",
            "--backend",
            "cpu",
            "--obstacles",
            WALL,
            "--range",
            "4",
            "--label-grid",
            file.to_str().unwrap(),
        ],
        "2,2\n8,3\n8,8\n",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.contains("uncovered_mass\n"), "{stdout}");
    let text = std::fs::read_to_string(&file).unwrap();
    let rows: Vec<Vec<i64>> = text
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 16);
    assert!(rows.iter().all(|r| r.len() == 24));
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let config = EngineConfig::new(world, Grid::new(24, 16).unwrap())
        .backend(Backend::Cpu)
        .obstacles(Some(Obstacles::parse(WALL, &world).unwrap()))
        .range(Some(4.0))
        .read_labels(true);
    let mut engine = Engine::new(config).unwrap();
    let p = [(2.0, 2.0), (8.0, 3.0), (8.0, 8.0)].map(|(x, y)| swarmcover::glam::DVec2::new(x, y));
    let stats = engine
        .integrate(&Density::uniform(1.0).unwrap(), 0.0, &p)
        .unwrap();
    let want: Vec<i64> = stats
        .labels
        .unwrap()
        .iter()
        .map(|&l| if l == NO_LABEL { -1 } else { l as i64 })
        .collect();
    assert_eq!(rows.concat(), want);
    // Row 0 is at y0: the wall's bottom cells (columns 11 and 12) are blocked there.
    assert_eq!(&rows[0][11..13], &[-1, -1]);
    assert!(rows[0][0] == 0 && rows[15][23] == 2);
}

#[test]
fn bad_obstacles_get_one_line_errors_and_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("labels.csv");
    let f = file.to_str().unwrap();
    for (args, needle) in [
        (vec!["--obstacles", "rect:x0=1,y0=1,x1=0,y1=2"], "x0 < x1"),
        (
            vec!["--obstacles", "polygon:x=0;2;2;0,y=0;2;0;2"],
            "must be simple",
        ),
        (
            vec!["--obstacles", "rect:x0=-1,y0=-1,x1=11,y1=11"],
            "no free space",
        ),
        (vec!["--range", "-2"], "range must be"),
    ] {
        let mut a = args.clone();
        a.extend(["--grid", "16", "--label-grid", f]);
        let out = cells(&a, "1,1\n");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!file.exists());
    }
    // The GPU backend takes obstacles: the same label grid as the CPU's, or a one-line
    // error when there is no adapter.
    let grids: Vec<Option<String>> = ["cpu", "gpu"]
        .iter()
        .map(|backend| {
            let out = cells(
                &[
                    "--obstacles",
                    "disc:cx=5,cy=5,r=1",
                    "--backend",
                    backend,
                    "--grid",
                    "16",
                    "--label-grid",
                    f,
                ],
                "1,1\n8,8\n",
            );
            let err = String::from_utf8_lossy(&out.stderr);
            if !out.status.success() {
                assert!(
                    err.contains("adapter") && err.trim().lines().count() == 1,
                    "{backend}: {err}"
                );
                return None;
            }
            Some(std::fs::read_to_string(&file).unwrap())
        })
        .collect();
    assert!(grids[0].is_some());
    if let Some(gpu) = &grids[1] {
        assert_eq!(grids[0].as_ref(), Some(gpu));
    }
}
