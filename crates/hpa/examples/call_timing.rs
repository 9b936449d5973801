//! The time of one call of the work the Python package wraps, in Rust, to measure the package's
//! overhead against (`examples/python/overhead.py` times the same calls from Python):
//! `cargo run --release -p hpa --example call_timing`.
//!
//! Prints the median wall time of 30 calls of a 6-day hc20 simulation (1-minute samples) and of
//! a 6-day closed loop with the recommended controller, both of the primary patient.

use std::time::Instant;

use clap::{Args, FromArgMatches};
use hpa::cli::{mpc, simulate};
use hpa_core::patient::{Patient, Preset};

fn parse<A: Args + FromArgMatches>(argv: &[&str]) -> A {
    let cmd = A::augment_args(clap::Command::new("hpa").no_binary_name(true));
    A::from_arg_matches(&cmd.get_matches_from(argv)).expect("arguments")
}

fn median_ms(mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..30)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    let p = Patient::preset(Preset::Primary);
    let s: simulate::Args = parse(&["--patient=primary", "--regimen=hc20", "--days=6"]);
    let sim = median_ms(|| {
        simulate::trajectory(&s, &p, &[]).expect("simulate");
    });
    let m: mpc::Args = parse(&["--patient=primary", "--reference=10", "--out=.", "--days=6"]);
    let cl = median_ms(|| {
        mpc::closed_loop(&m, &p).expect("mpc");
    });
    println!("simulate 6 d hc20: {sim:.2} ms");
    println!("mpc 6 d recommended: {cl:.2} ms");
}
