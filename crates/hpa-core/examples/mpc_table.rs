//! Prints the table of docs/mpc.md: the six seed cases (primary/secondary AI × references 10,
//! 15, sin) under the `paper` and `recommended` presets, 6 days each.
//!
//! `cargo run --release -p hpa-core --example mpc_table`

use hpa_core::closed_loop::run_closed_loop;
use hpa_core::control::MpcConfig;
use hpa_core::patient::{Patient, Preset};
use hpa_core::reference::Reference;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!(
        "| patient | reference | preset | daily doses (mg, days 1–6) | mean cortisol | range (day 2–6) | RMSE (µg/dL) | feasible |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for preset in [Preset::Primary, Preset::Secondary] {
        let patient = Patient::preset(preset);
        for r in [
            Reference::Constant(10.0),
            Reference::Constant(15.0),
            Reference::Sin,
        ] {
            for cfg in [MpcConfig::paper(), MpcConfig::recommended()] {
                let t0 = std::time::Instant::now();
                let res = run_closed_loop(&patient, &cfg, &r, 6)?;
                let m = res.metrics;
                let totals: Vec<String> = res
                    .daily_totals_mg
                    .iter()
                    .map(|d| format!("{d:.0}"))
                    .collect();
                println!(
                    "| {} | {} | {} | {} | {:.2} | {:.2}–{:.2} | {:.3} | {} |",
                    preset.name(),
                    r.label(),
                    cfg.preset,
                    totals.join(" "),
                    m.mean_cortisol_ug_dl,
                    m.min_cortisol_ug_dl,
                    m.max_cortisol_ug_dl,
                    m.rmse_ug_dl,
                    if res.feasible { "yes" } else { "no" },
                );
                eprintln!(
                    "  ({:.2} s, {} solves, {} exact nodes)",
                    t0.elapsed().as_secs_f64(),
                    res.solver.solves,
                    res.solver.exact_nodes
                );
            }
        }
    }
    Ok(())
}
