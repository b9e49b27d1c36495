//! The `memsweep` command line: parses arguments, dispatches to `memsweep::commands`, prints
//! errors. Exit codes: 0 success, 1 failure, 2 bad input, 3 interrupted (resumable).

use clap::{Parser, Subcommand, ValueEnum};
use memsweep::commands::{self, CommandError};
use memsweep::simulate::Protocol;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "memsweep", version, about = "Memory formation in dense persistent active matter: AQS/AQRD oscillatory sweeps")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum ProtocolArg {
    Aqs,
    Aqrd,
}

#[derive(Subcommand)]
enum Command {
    /// Run one task (ramp + T cycles) and write its HDF5 file.
    Run {
        /// Config file (configs/*.toml).
        #[arg(long, default_value = "configs/small.toml")]
        config: PathBuf,
        /// aqs (global shear) or aqrd (random displacement field).
        #[arg(long, value_enum)]
        protocol: ProtocolArg,
        /// γmax (AQS) or ũmax/L (AQRD); a whole number of steps.
        #[arg(long)]
        amplitude: f64,
        /// Correlation length ξ (AQRD).
        #[arg(long)]
        xi: Option<f64>,
        /// Seed index (fixes the initial state and the field noise).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Base seed of the random streams (§10).
        #[arg(long, default_value_t = 0)]
        job_seed: u64,
        /// Number of cycles T (overrides [drive] cycles).
        #[arg(long)]
        cycles: Option<usize>,
        /// Start from this configuration: a memsweep .h5 file or the plain-text format.
        #[arg(long)]
        initial: Option<PathBuf>,
        /// With an .h5 --initial: "initial" or a snapshot index t.
        #[arg(long, default_value = "initial")]
        initial_snapshot: String,
        /// With an .h5 --initial: the row (task) to take it from.
        #[arg(long, default_value_t = 0)]
        initial_row: usize,
        /// Output HDF5 file.
        #[arg(short, long)]
        output: PathBuf,
        /// Replace an existing output.
        #[arg(long)]
        force: bool,
        /// Print the summary as one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
}

fn main() {
    let cli = Cli::parse();
    let result: Result<(), CommandError> = match cli.command {
        Command::Run {
            config,
            protocol,
            amplitude,
            xi,
            seed,
            job_seed,
            cycles,
            initial,
            initial_snapshot,
            initial_row,
            output,
            force,
            json,
            quiet,
        } => commands::run::run(&commands::run::RunArgs {
            config,
            protocol: match protocol {
                ProtocolArg::Aqs => Protocol::Aqs,
                ProtocolArg::Aqrd => Protocol::Aqrd,
            },
            amplitude,
            xi,
            seed,
            job_seed,
            cycles,
            initial,
            initial_snapshot,
            initial_row,
            output,
            force,
            json,
            quiet,
        }),
    };
    if let Err(e) = result {
        eprintln!("memsweep: error: {e}");
        std::process::exit(e.exit_code());
    }
}
