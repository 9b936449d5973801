//! `hpa`: the command-line edge of hpa. Parses arguments, reads and writes files, and turns
//! errors into one clear message; the commands live in the `hpa` library, all the science in
//! `hpa-core`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use hpa::{cli, web};

/// A virtual assistant for cortisol replacement in adrenal insufficiency: simulate the HPA axis,
/// simulate hydrocortisone regimens, and recommend doses by model predictive control.
#[derive(Parser)]
#[command(name = "hpa", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Stop a command that runs longer than this many seconds with an error, removing its
    /// unfinished outputs [default: 600; none for `trial`, whose length grows with the cohort]
    /// (not for `serve`, whose requests have their own limit).
    #[arg(
        long,
        global = true,
        value_name = "SECONDS",
        allow_negative_numbers = true
    )]
    time_limit: Option<f64>,
}

/// Default `--time-limit` [s] of every command but `trial`: far above any documented run
/// (`reproduce` takes about 1.5 s, a 730-day `mpc` a few seconds), short enough that a run that
/// cannot end is stopped.
const DEFAULT_TIME_LIMIT_S: f64 = 600.0;

#[derive(Subcommand)]
enum Command {
    /// Simulate a patient under a hydrocortisone regimen and write a CSV trajectory.
    Simulate(cli::simulate::Args),
    /// Print the equilibrium of the circadian-averaged, untreated patient.
    Equilibrium(cli::equilibrium::Args),
    /// Print the paper's design model: linearization at the untreated equilibrium, ZOH at Ts.
    Linearize(cli::linearize::Args),
    /// Fit the patient to measured cortisol (a day curve) under their dose history: writes
    /// patient.toml, fit.json, fit.svg and fit.png. Exit status 3: written with warnings.
    Fit(cli::fit::Args),
    /// Recommend hydrocortisone doses by MPC in closed loop with the simulated patient.
    Mpc(Box<cli::mpc::Args>),
    /// Recommend the next days' doses from the doses a patient took and the cortisol measured.
    Next(Box<cli::next::Args>),
    /// Compare candidate daily regimens for one patient side by side (metrics, measurements).
    Compare(Box<cli::compare::Args>),
    /// Reproduce every experiment and figure of the seed paper: CSV, SVG, PNG and report.md.
    Reproduce(cli::reproduce::Args),
    /// Run an in-silico trial: a virtual cohort under dosing policies (and `trial merge`).
    Trial(Box<cli::trial::Args>),
    /// Serve the physician's web assistant on a local port (loopback by default).
    Serve(web::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Serve(a) => web::run(a),
        command => {
            let default = (!matches!(command, Command::Trial(_))).then_some(DEFAULT_TIME_LIMIT_S);
            cli::time_limit::run_within(cli.time_limit.or(default), move || run(command))
        }
    };
    report(result)
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate(a) => cli::simulate::run(a),
        Command::Equilibrium(a) => cli::equilibrium::run(a),
        Command::Linearize(a) => cli::linearize::run(a),
        Command::Mpc(a) => cli::mpc::run(*a),
        Command::Next(a) => cli::next::run(*a),
        Command::Compare(a) => cli::compare::run(*a),
        Command::Fit(a) => cli::fit::run(a).and_then(|warned| {
            if warned {
                Err(cli::fit::WrittenWithWarnings.into())
            } else {
                Ok(())
            }
        }),
        Command::Reproduce(a) => cli::reproduce::run(a),
        Command::Trial(a) => cli::trial::run(*a),
        Command::Serve(a) => web::run(a),
    }
}

/// The exit code of a result, with its message on stderr.
fn report(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // `hpa fit` wrote its files; the warnings are already on stderr.
        Err(e) if e.downcast_ref::<cli::fit::WrittenWithWarnings>().is_some() => {
            ExitCode::from(cli::fit::EXIT_WARNINGS)
        }
        Err(e) => {
            hpa::note!("hpa: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
