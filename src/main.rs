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

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Every flag that takes a number or a list of numbers accepts a value that starts with
    /// `-` after a space (`--world -5,-5,5,5`, `--gains -0.7,1.3`, `--time -1`), so a
    /// negative number is parsed and judged by the flag's own parser instead of being taken
    /// for an unknown flag. Paths, enums and the free-text `--preset` / `--density` /
    /// `--obstacles` (and
    /// sweep's `--set KEY=...` and `--only ID`, which start with a name) are left strict, so
    /// `--out --force` stays an error rather than a directory named `--force`.
    #[test]
    fn every_numeric_flag_accepts_a_leading_minus() {
        let text_flags = ["preset", "density", "obstacles", "sets", "only"];
        let mut checked = 0;
        let mut cli = Cli::command();
        cli.build();
        for sub in cli.get_subcommands() {
            for arg in sub.get_arguments() {
                let takes_value = arg.get_action().takes_values();
                if arg.is_positional() || !takes_value {
                    continue;
                }
                let path = arg.get_value_parser().type_id()
                    == std::any::TypeId::of::<std::path::PathBuf>();
                let choices = !arg.get_possible_values().is_empty();
                let text = text_flags.contains(&arg.get_id().as_str());
                if path || choices || text {
                    continue;
                }
                assert!(
                    arg.is_allow_hyphen_values_set(),
                    "`{} --{}` takes numbers but rejects a value starting with `-`",
                    sub.get_name(),
                    arg.get_id()
                );
                checked += 1;
            }
        }
        assert!(checked >= 10, "only {checked} numeric flags found");
    }
}
