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
    /// Run a scenario closed-loop; writes metrics.csv and summary.json.
    Run(cli::run::RunArgs),
    /// Run one scenario under several controllers and print one table.
    Compare(cli::compare::CompareArgs),
    /// Time one integration step per backend x grid x N; prints a markdown table.
    Bench(cli::bench::BenchArgs),
    /// Redraw a run's plots (DIR/plots/*.png) from its metrics.csv.
    Plot(cli::plot::PlotArgs),
    /// Run the product of lists of controllers, seeds and scenario keys; writes results.csv.
    Sweep(cli::sweep::SweepArgs),
    /// Regenerate the measured tables in docs/ (or check them with --check).
    Docs(cli::docs::DocsArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Cells(args)) => cli::cells::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Info(args)) => cli::info::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Run(args)) => cli::run::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Compare(args)) => cli::compare::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Bench(args)) => cli::bench::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Plot(args)) => {
            cli::plot::run(&args, &mut std::io::stdout().lock(), &mut std::io::stderr())
        }
        Some(Command::Sweep(args)) => cli::sweep::run(&args, &mut std::io::stdout().lock()),
        Some(Command::Docs(args)) => cli::docs::run(&args, &mut std::io::stdout().lock()),
        // No subcommand: the paper preset with BGF into ./out.
        None => cli::run::run(&cli::run::RunArgs::default(), &mut std::io::stdout().lock()),
    };
    if let Err(e) = result {
        eprintln!("swarmcover: {e}");
        std::process::exit(e.exit_code());
    }
}
