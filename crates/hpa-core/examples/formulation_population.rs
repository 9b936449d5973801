//! The share of a population below 3 µg/dL at 07:00 under each formulation's clinical plan
//! (hpa_core::formulation_plan), each patient planned on their own model against the healthy
//! profile from the untreated state, the plan's third day measured (docs/formulations.md).
//!
//!     cargo run --release -p hpa-core --example formulation_population [N] [SEED]

use hpa_core::control::reference::Reference;
use hpa_core::control::zone::{ClockWindow, LOW_UG_DL, Zone};
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::DoseModel;
use hpa_core::formulation::Formulation;
use hpa_core::formulation_plan::{
    PlanSetup, last_day_cortisol_at, plan_formulation, plan_trajectory,
};
use hpa_core::plant::simulate::PlantState;
use hpa_core::population::Population;

/// Per formulation: (patients below 3 µg/dL at 07:00, planned, failed, daily mg summed).
type Tally = [(usize, usize, usize, f64); 4];

fn tally(pop: &Population, zone: &Zone, seed: u64, ids: impl Iterator<Item = u64>) -> Tally {
    let mut t: Tally = [(0, 0, 0, 0.0); 4];
    for i in ids {
        let Ok((p, _)) = pop.draw(seed, i) else {
            continue;
        };
        let Ok(eq) = equilibrium(&p) else { continue };
        let setup = PlanSetup::guideline(&p, PlantState::new(eq.state), zone);
        for (k, f) in Formulation::ALL.into_iter().enumerate() {
            let run = plan_formulation(&setup, f)
                .and_then(|plan| Ok((plan_trajectory(&setup, &plan)?, plan.daily_mg)));
            match run {
                Ok((tr, mg)) => {
                    t[k].0 += usize::from(last_day_cortisol_at(&tr, 420.0) < LOW_UG_DL);
                    t[k].1 += 1;
                    t[k].3 += mg;
                }
                Err(_) => t[k].2 += 1,
            }
        }
    }
    t
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).map_or(1000, |s| s.parse().unwrap());
    let seed: u64 = args.get(2).map_or(2026, |s| s.parse().unwrap());
    let pop = Population::builtin("primary-hc", DoseModel::Oral).unwrap();
    let zone = Zone::new(Reference::healthy(), ClockWindow::WAKING);
    let start = std::time::Instant::now();
    let halves: Vec<Tally> = std::thread::scope(|s| {
        let (pop, zone) = (&pop, &zone);
        let h: Vec<_> = (0..2u64)
            .map(|half| s.spawn(move || tally(pop, zone, seed, (half..n).step_by(2))))
            .collect();
        h.into_iter().map(|h| h.join().unwrap()).collect()
    });
    println!(
        "primary-hc population, {n} patients, seed {seed}, {:.1} s",
        start.elapsed().as_secs_f64()
    );
    println!("formulation,below_3_at_0700,share,planned,failed,mean_daily_mg");
    for (k, f) in Formulation::ALL.into_iter().enumerate() {
        let (low, planned, failed, mg) = (0..2).fold((0, 0, 0, 0.0), |a, h| {
            let t = halves[h][k];
            (a.0 + t.0, a.1 + t.1, a.2 + t.2, a.3 + t.3)
        });
        println!(
            "{},{low},{:.3},{planned},{failed},{:.1}",
            f.name(),
            low as f64 / planned.max(1) as f64,
            mg / planned.max(1) as f64
        );
    }
}
