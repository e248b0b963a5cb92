//! `dfinenet`: the command-line front end. Subcommands live in their own modules.

mod sim;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "dfinenet", version, about = "DFineNet-RT: dense depth and ego-motion from RGB + sparse depth")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a synthetic RGB-D sequence with exact ground truth, in the TUM layout.
    Sim(sim::SimArgs),
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let result = match Cli::parse().command {
        Command::Sim(args) => sim::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
