//! Prints the table of docs/mpc.md: the six seed cases (primary/secondary AI × references 10,
//! 15, sin) under the `paper` and `recommended` presets, 6 days each.
//!
//! `cargo run --release -p hpa-core --example mpc_table [bolus|oral] [sparse]`: the dose model
//! (default bolus) and, with `sparse`, cortisol measured only at 07:00, 13:00 and 19:00 with
//! 1 µg/dL assay noise (seed 1) instead of every hour without noise.

use hpa_core::closed_loop::run_closed_loop;
use hpa_core::control::reference::Reference;
use hpa_core::control::{ControllerSettings, Scenario};
use hpa_core::dosing::DoseModel;
use hpa_core::patient::{Patient, Preset};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let oral = args.iter().any(|a| a == "oral");
    let sparse = args.iter().any(|a| a == "sparse");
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
            for mut cfg in [
                ControllerSettings::paper(),
                ControllerSettings::recommended(),
            ] {
                let mut scenario = Scenario::paper(6);
                if oral {
                    cfg.dose_model = DoseModel::Oral;
                }
                if sparse {
                    scenario.measurement_times_min = Some(vec![420.0, 780.0, 1140.0]);
                    scenario.assay_noise_sd_ug_dl = 1.0;
                }
                let t0 = std::time::Instant::now();
                let res = run_closed_loop(&patient, &cfg, &scenario, &r)?;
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
                    cfg.preset.name(),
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
