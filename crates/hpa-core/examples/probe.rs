use hpa_core::{dosing::*, equilibrium::*, patient::*, simulate::*};
fn main() {
    for p in Preset::ALL {
        let pat = Patient::preset(p);
        let eq = equilibrium(&pat).unwrap();
        println!(
            "{:?} eq {:?} res {:e} it {} cmean {} ev {:?}",
            p,
            eq.state,
            eq.residual,
            eq.iterations,
            eq.circadian_mean,
            eigenvalues(&eq.jacobian)
        );
        for reg in [Regimen { items: vec![] }, Regimen::hc20()] {
            for dm in [DoseModel::Bolus, DoseModel::Oral] {
                let plant = Plant::new(&pat, dm);
                let t0 = std::time::Instant::now();
                let tr = simulate(
                    &plant,
                    PlantState::new(eq.state),
                    &reg.events(6),
                    8640.0,
                    1.0,
                )
                .unwrap();
                let day6: Vec<&[f64; 3]> = tr.x.iter().skip(7200).collect();
                let mx = day6.iter().map(|x| x[2]).fold(f64::MIN, f64::max);
                let mn = day6.iter().map(|x| x[2]).fold(f64::MAX, f64::min);
                let mean: f64 = day6.iter().map(|x| x[2]).sum::<f64>() / day6.len() as f64;
                let crh = day6.iter().map(|x| x[0]).fold(f64::MIN, f64::max);
                let acth = day6.iter().map(|x| x[1]).fold(f64::MIN, f64::max);
                println!(
                    "  {:?} {} total {} day6 cort min {:.3} mean {:.3} max {:.3} maxcrh {:.3} maxacth {:.3} in {:?}",
                    dm,
                    reg.daily_total_mg(),
                    tr.t_min.len(),
                    mn,
                    mean,
                    mx,
                    crh,
                    acth,
                    t0.elapsed()
                );
            }
        }
    }
}
