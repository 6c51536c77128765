//! The `swarmcover` binary: see `swarmcover --help`.

use clap::{Parser, Subcommand};
use swarmcover::cli;

/// Multi-agent coverage control on dense grids (wgpu compute, exact CPU reference).
#[derive(Parser)]
#[command(name = "swarmcover", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Mass, centroid and cost of each agent's Voronoi cell, as CSV.
    Cells(cli::cells::CellsArgs),
    /// The GPU adapters found, which one `--backend auto` takes and why, and their limits.
    Info(cli::info::InfoArgs),
    /// Redraw a run's plots (DIR/plots/*.png) from its metrics.csv.
    Plot(cli::plot::PlotArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Cells(args)) => cli::cells::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Info(args)) => cli::info::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Plot(args)) => cli::plot::run(&args, &mut std::io::stdout().lock()),
        None => {
            eprintln!("swarmcover: no command given; see `swarmcover --help`");
            std::process::exit(2);
        }
    };
    if let Err(e) = result {
        eprintln!("swarmcover: {e}");
        std::process::exit(1);
    }
}
