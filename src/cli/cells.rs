//! `swarmcover cells`: one integration of agent positions read as CSV.

use crate::error::{Error, Result};
use crate::obstacles::Obstacles;
use crate::{Backend, Density, Engine, EngineConfig, LabelMethod};
use std::io::Write;

pub use super::positions_csv::read_positions;

/// Arguments of `swarmcover cells`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    printf '2,2\\n7,6\\n' | swarmcover cells --world 0,0,10,10 --grid 256x256 \\\n      \
    --density ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001\n  \
    swarmcover cells --world 0,0,10,10 --grid 512 --density uniform --agents agents.csv --neighbours")]
pub struct CellsArgs {
    /// World rectangle in metres: x0,y0,x1,y1.
    #[arg(long, default_value = "0,0,10,10", allow_hyphen_values = true)]
    pub world: String,
    /// Grid size: WxH cells (or N for NxN).
    #[arg(long, default_value = "256x256", allow_hyphen_values = true)]
    pub grid: String,
    /// Density SPEC: uniform | ring:... | gauss:... | image:PATH[,scale=..], joined with `+`.
    #[arg(long, default_value = "uniform")]
    pub density: String,
    /// Time (s) at which to evaluate time-dependent densities.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub time: f64,
    /// Where to compute.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Labelling: auto, exact, or jfa.
    #[arg(long, default_value = "auto", value_parser = ["auto", "exact", "jfa"])]
    pub labels: String,
    /// CSV file of agent positions `x,y` (an optional header line, quoted fields allowed);
    /// stdin when omitted.
    #[arg(long)]
    pub agents: Option<std::path::PathBuf>,
    /// Also print the neighbour pairs `k,l` after the agent rows.
    #[arg(long)]
    pub neighbours: bool,
    /// Obstacle SPEC: rect:x0=,y0=,x1=,y1= | disc:cx=,cy=,r= | polygon:x=X1;X2;..,y=Y1;Y2;..
    /// | image:PATH[,threshold=T], joined with `+`. Cells are then labelled geodesically
    /// (shortest obstacle-avoiding path); CPU backend.
    #[arg(long)]
    pub obstacles: Option<String>,
    /// Sensing range (m): cells farther than it from their agent belong to nobody; their
    /// mass is printed as `uncovered_mass`. CPU backend.
    #[arg(long, allow_hyphen_values = true)]
    pub range: Option<f64>,
    /// Write the owner of every cell to FILE: H lines of W comma-separated integers, the
    /// first line the row at y0, -1 for blocked and unowned cells (`--labels` names the
    /// labelling method).
    #[arg(long, value_name = "FILE")]
    pub label_grid: Option<std::path::PathBuf>,
}

/// The label grid as text: `height` lines of `width` comma-separated owners, row 0 (at y0)
/// first, `-1` for [`crate::labels::NO_LABEL`].
pub fn label_grid_text(labels: &[u32], width: usize) -> String {
    let mut text = String::with_capacity(labels.len() * 3);
    for row in labels.chunks(width) {
        for (i, &l) in row.iter().enumerate() {
            if i > 0 {
                text.push(',');
            }
            match l {
                crate::labels::NO_LABEL => text.push_str("-1"),
                l => text.push_str(&l.to_string()),
            }
        }
        text.push('\n');
    }
    text
}

/// Runs the command, writing CSV to `out`. Nothing is written unless everything succeeded.
pub fn run(args: &CellsArgs, out: &mut dyn Write) -> Result<()> {
    let world = super::parse_world(&args.world)?;
    let grid = super::parse_grid(&args.grid)?;
    let density = Density::parse(&args.density, &world)?;
    if !args.time.is_finite() {
        return Err(Error::NonFiniteTime(args.time));
    }
    let positions = match &args.agents {
        Some(path) => {
            let file = std::fs::File::open(path).map_err(|e| Error::Io {
                path: path.display().to_string(),
                source: e,
            })?;
            read_positions(std::io::BufReader::new(file), &path.display().to_string())?
        }
        None => read_positions(std::io::stdin().lock(), "stdin")?,
    };
    let labels = match args.labels.as_str() {
        "exact" => LabelMethod::Exact,
        "jfa" => LabelMethod::Jfa(Default::default()),
        _ => LabelMethod::Auto,
    };
    let obstacles = match &args.obstacles {
        Some(spec) => Some(Obstacles::parse(spec, &world)?),
        None => None,
    };
    let config = EngineConfig::new(world, grid)
        .backend(args.backend)
        .labels(labels)
        .neighbours(args.neighbours)
        .obstacles(obstacles)
        .range(args.range)
        .read_labels(args.label_grid.is_some());
    let mut engine = Engine::new(config)?;
    let stats = engine.integrate(&density, args.time, &positions)?;
    if let (Some(path), Some(grid_labels)) = (&args.label_grid, &stats.labels) {
        let text = label_grid_text(grid_labels, grid.width as usize);
        crate::atomic_file::write_atomic(path, text.as_bytes())?;
    }
    let mut text = String::from("agent,mass,cx,cy,cost,cells\n");
    for (k, a) in stats.agents.iter().enumerate() {
        text.push_str(&format!(
            "{k},{},{},{},{},{}\n",
            a.mass, a.centroid.x, a.centroid.y, a.cost, a.cells
        ));
    }
    if args.range.is_some() || args.obstacles.is_some() {
        text.push_str(&format!("uncovered_mass\n{}\n", stats.uncovered_mass));
    }
    if args.neighbours {
        text.push_str("k,l\n");
        for (k, l) in &stats.neighbours {
            text.push_str(&format!("{k},{l}\n"));
        }
    }
    out.write_all(text.as_bytes()).map_err(|e| Error::Io {
        path: "stdout".into(),
        source: e,
    })
}
