//! Implausible patient fields and regimens are refused by the API at their field, never replaced
//! by the preset: a typed half-life or rise per 10 mg outside its bounds, and a regimen the
//! patient takes now above 40 mg/day unless confirmed.

use axum::http::StatusCode;
use serde_json::json;

use super::test_requests::{post, refused};

fn w3_of_half_life_h(h: f64) -> f64 {
    std::f64::consts::LN_2 / (h * 60.0)
}

#[tokio::test]
async fn a_typed_half_life_or_rise_outside_its_bounds_is_refused_at_its_field() {
    let cases = [
        (json!({"w3": 0.0}), "params.w3", "positive"),
        (
            json!({"w3": w3_of_half_life_h(30.0)}),
            "params.w3",
            "half-life of 30 h",
        ),
        (
            json!({"w3": w3_of_half_life_h(0.25)}),
            "params.w3",
            "outside 0.5–12 h",
        ),
        (json!({"kappa": -0.5}), "params.kappa", "positive"),
        (
            json!({"kappa": 6.1}),
            "params.kappa",
            "rise per 10 mg of 61 µg/dL",
        ),
        (
            json!({"kappa": 549.2}),
            "params.kappa",
            "outside 2–50 µg/dL",
        ),
    ];
    for (params, field, words) in cases {
        let rec =
            json!({"patient": "primary-hc", "reference": "healthy", "days": 2, "params": params});
        refused("/api/recommend", rec, field, words).await;
        let sim = json!({"patient": "primary-hc", "regimen": "hc20", "days": 2, "params": params});
        refused("/api/simulate", sim, field, words).await;
    }
    let (s, v) = post(
        "/api/simulate",
        json!({"patient": "primary-hc", "kinetics": "linear", "regimen": "hc20", "days": 1,
               "params": {"w3": w3_of_half_life_h(1.6), "kappa": 2.0}}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
}

#[tokio::test]
async fn a_current_regimen_above_40_mg_a_day_needs_confirming() {
    let high = "08:00=60,14:00=30,20:00=20";
    let rec = |confirm: Option<bool>| {
        let mut b = json!({"patient": "primary-hc", "reference": "healthy", "days": 2,
                           "compare": false, "current_regimen": high, "start": "current_regimen"});
        if let Some(c) = confirm {
            b["confirm_high_regimen"] = json!(c);
        }
        b
    };
    refused(
        "/api/recommend",
        rec(None),
        "current_regimen",
        "110 mg/day is above 40 mg/day",
    )
    .await;
    refused(
        "/api/recommend",
        rec(Some(false)),
        "current_regimen",
        "confirm",
    )
    .await;
    let (s, v) = post("/api/recommend", rec(Some(true))).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary-hc", "reference": "healthy", "days": 2, "compare": false,
               "current_regimen": "08:00=20,14:00=10,20:00=10"}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "40 mg/day needs no confirmation: {v}");
    let fit = json!({"patient": "primary-hc", "regimen": high,
                     "measurements": [{"day": 2, "clock": "09:00", "cortisol_nmol_l": 900}]});
    refused("/api/fit", fit, "regimen", "110 mg/day is above 40 mg/day").await;
}

#[tokio::test]
async fn a_plan_on_an_implausible_fit_needs_the_acknowledgement() {
    let w3 = w3_of_half_life_h(6.66);
    let posterior = json!({"patient": "primary-hc", "dose_model": "oral",
        "parameters": {"w3": {"estimate": w3, "rse_percent": 5.0},
                       "kappa": {"estimate": 2.0, "rse_percent": 5.0}},
        "correlation": {"w3": {"w3": 1.0, "kappa": 0.0}, "kappa": {"w3": 0.0, "kappa": 1.0}}});
    let body = |ack: bool| {
        json!({"patient": "primary-hc", "kinetics": "linear", "dose_model": "oral", "params": {"w3": w3, "kappa": 2.0},
               "reference": "healthy", "days": 1, "compare": false, "posterior": posterior,
               "acknowledge_implausible_fit": ack})
    };
    refused(
        "/api/recommend",
        body(false),
        "posterior",
        "The fitted cortisol half-life, 6.66 h, is outside the published 1.2–2.1 h",
    )
    .await;
    let (s, v) = post("/api/recommend", body(true)).await;
    assert_eq!(s, StatusCode::OK, "{v}");
}
