//! `dfinenet`: the command-line front end. Subcommands live in their own modules.

mod demo;
mod evaluate;
mod input;
mod pictures;
mod play;
mod report;
mod run;
mod shipped;
mod sim;

use clap::{Parser, Subcommand};

// Engines reserve fixed memory for the frame path (design §8); this makes it possible.
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

#[derive(Parser)]
#[command(name = "dfinenet", version, about = "DFineNet-RT: dense depth and ego-motion from RGB + sparse depth")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job on an embedded default: shipped model on a simulated held-out sequence,
    /// accuracy vs baselines, latency, pictures.
    Demo(demo::DemoArgs),
    /// Run the engine over a TUM-layout folder: depth PNGs, trajectory, timings, metrics.
    Run(run::RunArgs),
    /// Score predicted depth and trajectories (and the classical baselines) against ground truth.
    Eval(evaluate::EvalArgs),
    /// Render a synthetic RGB-D sequence with exact ground truth, in the TUM layout.
    Sim(sim::SimArgs),
    /// Play a TUM-layout folder at its recorded rate into a running dfinenet-service and
    /// write its results like `run` (depth, trajectory, timings with end-to-end latency).
    Play(play::PlayArgs),
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let result = match Cli::parse().command {
        Command::Demo(args) => demo::run(args),
        Command::Run(args) => run::run(args),
        Command::Eval(args) => evaluate::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Play(args) => play::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
