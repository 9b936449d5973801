//! The formulations on the web API: `formulation` and `rates` of `/api/simulate` and
//! `formulations` of `/api/compare` translate to the application's requests, so the answers are
//! the command line's.

use axum::http::StatusCode;
use hpa_core::formulation::{Formulation, PumpBlock, PumpProgram};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::patient::Preset;
use serde_json::{Value, json};

use super::test_requests::{post, refused};
use crate::app::formulations::{FormulationsRequest, compare_formulations};
use crate::app::patient::PatientSpec;
use crate::app::simulate::SimulateRequest;

fn cortisol(v: &Value) -> Vec<f64> {
    v["trajectory"]["cortisol"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn the_simulate_fields_are_the_applications_formulation_and_pump_program() {
    let body = serde_json::from_value(json!({
        "patient": "primary-hc", "regimen": "07:00=2", "formulation": "pump",
        "rates": [{"start": "00:00", "end": "08:00", "mg_per_h": 1.2},
                  {"start": "19:00", "end": "24:00", "mg_per_h": 0.4}]}))
    .unwrap();
    let got = super::simulate::request(&body).unwrap();
    let mut want = SimulateRequest::new(PatientSpec::new(Preset::PrimaryHc));
    want.regimen = crate::app::parse::regimen("07:00=2").unwrap();
    want.formulation = Some(Formulation::Pump);
    let blocks = vec![
        PumpBlock {
            start_min: 0.0,
            end_min: 480.0,
            rate_mg_per_h: 1.2,
        },
        PumpBlock {
            start_min: 1140.0,
            end_min: DAY_MIN,
            rate_mg_per_h: 0.4,
        },
    ];
    want.pump = Some(PumpProgram::new(blocks, vec![]).unwrap());
    assert_eq!(got, want);
}

#[tokio::test]
async fn a_formulation_changes_the_curve_and_the_pump_runs_its_program() {
    let run = |extra: Value| async move {
        let mut body = json!({"patient": "primary-hc", "regimen": "07:00=20", "days": 2});
        body.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        let (s, v) = post("/api/simulate", body).await;
        assert_eq!(s, StatusCode::OK, "{v}");
        cortisol(&v)
    };
    let plain = run(json!({})).await;
    let ir = run(json!({"formulation": "ir"})).await;
    let efmody = run(json!({"formulation": "efmody"})).await;
    // ir is the oral dose model the -hc preset runs by default.
    assert_eq!(plain, ir);
    // Efmody's delayed release: lower cortisol an hour after the 07:00 dose of day 2.
    let at = (DAY_MIN + 480.0) as usize;
    assert!(efmody[at] < ir[at] - 1.0, "{} vs {}", efmody[at], ir[at]);
    let pump = run(json!({"formulation": "pump", "regimen": "none",
                          "rates": [{"start": "02:00", "end": "08:00", "mg_per_h": 2}]}))
    .await;
    let none = run(json!({"regimen": "none"})).await;
    let at = (DAY_MIN + 420.0) as usize;
    assert!(pump[at] > none[at] + 3.0, "{} vs {}", pump[at], none[at]);
}

#[tokio::test]
async fn bad_formulations_and_rates_are_refused_at_their_field() {
    let sim = |extra: Value| {
        let mut body = json!({"patient": "primary-hc", "regimen": "07:00=20", "days": 1});
        body.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        body
    };
    refused(
        "/api/simulate",
        sim(json!({"formulation": "xr"})),
        "formulation",
        "xr",
    )
    .await;
    refused(
        "/api/simulate",
        sim(json!({"formulation": "plenadren", "regimen": "07:00=7.5"})),
        "formulation",
        "whole",
    )
    .await;
    let rates = json!([{"start": "00:00", "end": "08:00", "mg_per_h": 1}]);
    refused(
        "/api/simulate",
        sim(json!({"rates": rates})),
        "rates",
        "the pump's",
    )
    .await;
    refused(
        "/api/simulate",
        sim(json!({"formulation": "pump"})),
        "rates",
        "none given",
    )
    .await;
    refused(
        "/api/simulate",
        sim(json!({"formulation": "pump",
                   "rates": [{"start": "00:00", "end": "25:00", "mg_per_h": 1}]})),
        "rates[0].end",
        "25:00",
    )
    .await;
}

#[tokio::test]
async fn compare_formulations_answers_the_applications_table() {
    let (s, v) = post(
        "/api/compare",
        json!({"patient": "primary-hc", "formulations": ["ir", "efmody", "pump"]}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let req = FormulationsRequest::new(
        PatientSpec::new(Preset::PrimaryHc),
        vec![Formulation::Ir, Formulation::Efmody, Formulation::Pump],
    );
    let want = compare_formulations(&req).unwrap().record();
    assert_eq!(v, want);
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<_> = rows.iter().map(|r| r["formulation"].clone()).collect();
    assert_eq!(names, [json!("ir"), json!("efmody"), json!("pump")]);
    assert_eq!(v["goal"]["kind"], "healthy");
    assert!(!rows[0]["intakes"].as_array().unwrap().is_empty(), "{v}");
    assert!(!rows[2]["rates"].as_array().unwrap().is_empty(), "{v}");
    // A goal given is the table's goal.
    let (s, w) = post(
        "/api/compare",
        json!({"patient": "primary-hc", "formulations": ["ir"], "reference": 10}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{w}");
    assert_ne!(w["rows"][0]["cost"], v["rows"][0]["cost"], "{w}");
}

#[tokio::test]
async fn compare_formulations_refuses_bad_names_and_the_regimens_fields() {
    let body = |extra: Value| {
        let mut b = json!({"patient": "primary-hc", "formulations": ["ir", "efmody"]});
        b.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        b
    };
    refused(
        "/api/compare",
        body(json!({"formulations": ["ir", "xr"]})),
        "formulations[1]",
        "xr",
    )
    .await;
    refused(
        "/api/compare",
        body(json!({"formulations": ["ir", "ir"]})),
        "formulations[1]",
        "twice",
    )
    .await;
    for (field, value) in [
        ("regimens", json!(["hc20"])),
        ("days", json!(3)),
        ("dose_model", json!("oral")),
        ("start_regimen", json!("hc20")),
    ] {
        refused(
            "/api/compare",
            body(json!({field: value})),
            field,
            "not taken",
        )
        .await;
    }
    refused(
        "/api/compare",
        json!({"patient": "primary-hc"}),
        "regimens",
        "none given",
    )
    .await;
}

#[tokio::test]
async fn compare_formulations_sends_each_plans_units_zone_and_curves_for_the_page() {
    let (s, v) = post(
        "/api/compare",
        json!({"patient": "primary-hc", "formulations": ["ir", "plenadren", "efmody", "pump"],
               "sample_min": 5}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let req = FormulationsRequest::new(
        PatientSpec::new(Preset::PrimaryHc),
        vec![
            Formulation::Ir,
            Formulation::Plenadren,
            Formulation::Efmody,
            Formulation::Pump,
        ],
    );
    let r = compare_formulations(&req).unwrap();
    let days = f64::from(hpa_core::formulation_plan::PLAN_DAYS);
    for (row, want) in v["rows"].as_array().unwrap().iter().zip(&r.rows) {
        let tr = &row["trajectory"];
        let t = tr["t_min"].as_array().unwrap();
        // Every 5 min over the plan's days, the last sample kept.
        assert_eq!(t[1].as_f64().unwrap(), 5.0, "{row}");
        assert_eq!(t.last().unwrap().as_f64().unwrap(), days * DAY_MIN, "{row}");
        // The curve is the row's: its 07:00 of the last day is the row's cortisol at 07:00.
        let at = ((days - 1.0) * DAY_MIN + 420.0) / 5.0;
        let c = tr["cortisol"][at as usize].as_f64().unwrap();
        assert!(
            (c - want.cortisol_0700_ug_dl).abs() < 1e-3 * c.max(1.0),
            "{c} vs {row}"
        );
        // The doses of the curves sum to the plan's daily dose on every day.
        let given: f64 = tr["dose_mg"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .sum();
        if want.plan.pump.is_none() {
            assert!(
                (given - days * want.plan.daily_mg).abs() < 1e-6,
                "{given} vs {row}"
            );
        }
        // Whole tablets or capsules make each intake of the oral forms.
        for i in row["intakes"].as_array().unwrap() {
            let units = &i["units"];
            if row["formulation"] == "ir" && units.is_null() {
                continue;
            }
            let made: f64 = units
                .as_array()
                .unwrap()
                .iter()
                .map(|u| u["count"].as_f64().unwrap() * u["strength_mg"].as_f64().unwrap())
                .sum();
            assert_eq!(made, i["dose_mg"].as_f64().unwrap(), "{row}");
        }
    }
    // The zone of the healthy profile, over one day.
    let zone = &v["zone"];
    assert_eq!(zone["t_min"].as_array().unwrap().len(), 288, "{zone}");
    assert_eq!(zone["waking"], "09:00-20:00");
    // Without sample_min the answer is the application's record (the command's and Python's).
    let (s, w) = post(
        "/api/compare",
        json!({"patient": "primary-hc", "formulations": ["ir", "plenadren", "efmody", "pump"]}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{w}");
    assert_eq!(w, r.record());
    refused(
        "/api/compare",
        json!({"patient": "primary-hc", "formulations": ["ir"], "sample_min": 0}),
        "sample_min",
        "1 to 60",
    )
    .await;
}
