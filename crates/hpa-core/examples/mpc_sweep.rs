//! Design sweep behind the `recommended` preset (docs/mpc.md): RMSE of the six seed cases for
//! variations of the paper's controller. `cargo run --release -p hpa-core --example mpc_sweep`

use hpa_core::closed_loop::run_closed_loop;
use hpa_core::control::reference::Reference;
use hpa_core::control::{ControllerSettings, OperatingPointChoice, Quantize, Scenario};
use hpa_core::patient::{Patient, Preset};

fn six(cfg: &ControllerSettings) -> Vec<f64> {
    let mut out = vec![];
    for preset in [Preset::Primary, Preset::Secondary] {
        let p = Patient::preset(preset);
        for r in [
            Reference::Constant(10.0),
            Reference::Constant(15.0),
            Reference::Sin,
        ] {
            out.push(
                run_closed_loop(&p, cfg, &Scenario::paper(6), &r)
                    .map_or(f64::NAN, |x| x.metrics.rmse_ug_dl),
            );
        }
    }
    out
}

fn main() {
    let base = six(&ControllerSettings::paper());
    println!("paper: {base:.3?}");
    for op in [
        OperatingPointChoice::Untreated,
        OperatingPointChoice::ReferenceMean,
    ] {
        for ff in [false, true] {
            for q in [Quantize::Round, Quantize::Exact] {
                for (np, nc) in [(10, 4), (24, 4), (30, 6), (36, 6), (48, 8)] {
                    let cfg = ControllerSettings {
                        operating_point: op,
                        affine_term: op == OperatingPointChoice::ReferenceMean,
                        circadian_feedforward: ff,
                        quantize: q,
                        horizon: np,
                        control_horizon: nc,
                        ..ControllerSettings::paper()
                    };
                    let r = six(&cfg);
                    let wins = r.iter().zip(&base).filter(|(a, b)| a < b).count();
                    let mean = r.iter().sum::<f64>() / 6.0;
                    println!(
                        "{:>10} ff={ff:<5} {:<5} Np={np:<2} Nc={nc}: mean {mean:.3} wins {wins}/6 {r:.3?}",
                        if op == OperatingPointChoice::Untreated {
                            "untreated"
                        } else {
                            "treated"
                        },
                        q.name()
                    );
                }
            }
        }
    }
}
