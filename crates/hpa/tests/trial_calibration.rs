//! The comparisons' 95 % intervals are honest: the interval of a 100-patient trial covers the
//! mean difference of a large trial of the same population (other seed) about 95 % of the time.
//! A smaller version of `cargo run --release -p hpa --example trial_calibration` (a
//! 10,000-patient truth and 100 seeds; figures in docs/trial.md): a 2,000-patient truth and 60
//! seeds of two fixed regimens over 2 days. The truth's own sampling error (1/√20 of a small
//! trial's) lowers the expected coverage to about 94 %.

use hpa::app::trial::{PopulationInput, TrialRequest, spec};
use hpa::trial::calibration::calibrate;

#[test]
fn a_100_patient_interval_covers_the_large_trial_difference_about_95_percent_of_the_time() {
    let mut req = TrialRequest::new(
        PopulationInput::Builtin("primary-hc".into()),
        1,
        0,
        vec!["hc20".into(), "regimen:08:00=10,14:00=5,20:00=5".into()],
    );
    req.days = 2;
    let spec = spec(&req).unwrap();
    let result = calibrate(&spec, 2000, 100, 60, None).unwrap();
    assert_eq!(result.len(), 1);
    let (mut covered, mut trials) = (0, 0);
    for m in &result[0].metrics {
        assert_eq!(m.trials, 60, "{}", m.key);
        // 20 mg a day in three doses at 08:00/14:00/20:00 under both: the same dose and day
        // counts (and the same broken bedtime rule) for every patient, a difference of 0.
        if [
            "mean_daily_mg",
            "zero_dose_days",
            "once_daily_days",
            "min_doses_per_day",
            "max_doses_per_day",
            "hard_stop_violations",
        ]
        .contains(&m.key)
        {
            assert!(
                m.degenerate && m.truth == 0.0 && m.coverage() == 1.0,
                "{}",
                m.key
            );
            continue;
        }
        assert!(!m.degenerate, "{}", m.key);
        // Each metric on its own (60 trials: a binomial spread of about ±3 %).
        assert!(
            (0.85..=1.0).contains(&m.coverage()),
            "{}: {}/{}",
            m.key,
            m.covered,
            m.trials
        );
        covered += m.covered;
        trials += m.trials;
    }
    let pooled = covered as f64 / trials as f64;
    assert!(
        (0.90..=0.99).contains(&pooled),
        "pooled coverage {covered}/{trials}"
    );
}
