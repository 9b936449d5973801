//! The clinical safeguards of `/api/recommend`: the goal's physiological floor, the published
//! healthy profile, the warnings in clinical words, and the trace of every answer.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use hpa_core::control::reference::healthy_ug_dl;
use hpa_core::dosing::Regimen;
use hpa_core::plant::simulate::Trajectory;
use http_body_util::BodyExt;
use serde_json::{Value, json};
use tower::ServiceExt;

use super::router;
use super::test_requests::post;
use super::warnings::{below_current_warning, daily_total_warnings, low_outside_night_warning};

fn warnings(v: &Value) -> Vec<String> {
    v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap().to_string())
        .collect()
}

#[tokio::test]
async fn a_goal_below_the_physiological_floor_is_refused_not_planned_as_zero() {
    for reference in [json!(0), json!("0"), json!(1.4), json!([[0, 0], [720, 2]])] {
        let (s, v) = post(
            "/api/recommend",
            json!({"patient": "primary", "reference": reference, "days": 1, "compare": false}),
        )
        .await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{reference}: {v}");
        assert_eq!(v["field"], "reference");
        assert!(
            v["error"]
                .as_str()
                .unwrap()
                .contains("physiological floor of 1.5"),
            "{v}"
        );
    }
    // A missing goal is named too (the page checks an empty box before asking).
    let (s, v) = post("/api/recommend", json!({"patient": "primary"})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
    assert!(v["error"].as_str().unwrap().contains("reference"), "{v}");
}

#[tokio::test]
async fn the_healthy_goal_is_the_published_profile() {
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "secondary", "reference": "healthy", "days": 1, "compare": false,
               "sample_min": 10}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let t = v["trajectory"]["t_min"].as_array().unwrap();
    let r = v["trajectory"]["reference"].as_array().unwrap();
    let at = |m: f64| {
        r[t.iter().position(|x| x.as_f64() == Some(m)).unwrap()]
            .as_f64()
            .unwrap()
    };
    // Debono 2009: 15.5 µg/dL at about 08:30, below 2 at about 00:20.
    assert!((at(510.0) - 15.5).abs() < 0.01, "{}", at(510.0));
    assert!(at(20.0) < 2.0 && at(20.0) > 1.5);
    let (imax, _) = r
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.as_f64().unwrap().total_cmp(&b.1.as_f64().unwrap()))
        .unwrap();
    assert_eq!(t[imax].as_f64(), Some(510.0));
    assert!(
        (v["goal"]["daily_mean_ug_dl"].as_f64().unwrap() - 6.41).abs() < 0.02,
        "{v}"
    );
}

#[tokio::test]
async fn warnings_speak_of_the_usual_dose_and_of_a_cut() {
    // A goal of 2 µg/dL needs little hydrocortisone: below 15 mg/day and far below hc25.
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 2, "days": 2, "compare": false, "preset": "recommended",
               "current_regimen": "hc25", "start": "current_regimen", "sample_min": 60}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let w = warnings(&v);
    assert!(
        w.iter()
            .any(|w| w.contains("below the usual replacement of 15–25 mg/day")),
        "{w:?}"
    );
    assert!(
        w.iter()
            .any(|w| w.contains("more than a third below the 25 mg/day")),
        "{w:?}"
    );
}

#[test]
fn daily_totals_outside_15_to_25_are_named_with_their_days() {
    let w = daily_total_warnings(&[30.0, 25.0, 25.0, 10.0, 10.0]);
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(
        w[0].contains("10 mg on days 4, 5") && w[0].contains("adrenal crisis"),
        "{w:?}"
    );
    assert!(
        w[1].contains("30 mg on day 1") && w[1].contains("mortality"),
        "{w:?}"
    );
    assert!(daily_total_warnings(&[15.0, 20.0, 25.0]).is_empty());
}

#[test]
fn a_cut_of_more_than_a_third_is_warned_from_day_2() {
    let hc20 = Regimen::hc20();
    // Day 1 is the start-up and does not count: days 2–3 average 12.5 mg, below 2/3 of 20.
    assert!(below_current_warning(&[30.0, 10.0, 15.0], &hc20).is_some());
    assert!(below_current_warning(&[5.0, 15.0, 15.0], &hc20).is_none());
    assert!(below_current_warning(&[5.0, 5.0], &Regimen { items: vec![] }).is_none());
}

fn trajectory(cortisol: impl Fn(f64) -> f64, days: u32) -> Trajectory {
    let t_min: Vec<f64> = (0..=days * 1440).map(f64::from).collect();
    let n = t_min.len();
    Trajectory {
        x: t_min.iter().map(|&t| [1.0, 1.0, cortisol(t)]).collect(),
        t_min,
        gut_mg: vec![0.0; n],
        dose_mg: vec![0.0; n],
    }
}

#[test]
fn the_normal_night_time_dip_alone_is_not_a_low_cortisol_warning() {
    assert_eq!(
        low_outside_night_warning(&trajectory(healthy_ug_dl, 3)),
        None
    );
    // 2 µg/dL from 10:00 to 12:00 on day 2 (and 12:00–13:00 on day 1, the start-up, not counted) (day 1 is the start-up and not counted).
    let dip = |t: f64| {
        if (2040.0..2160.0).contains(&t) || (720.0..780.0).contains(&t) {
            2.0
        } else {
            healthy_ug_dl(t)
        }
    };
    let w = low_outside_night_warning(&trajectory(dip, 3)).unwrap();
    // A 10-minute dip (the edge of a dose interval) alone is not worth a warning.
    let blip = |t: f64| {
        if (3000.0..3010.0).contains(&t) {
            2.0
        } else {
            healthy_ug_dl(t)
        }
    };
    assert_eq!(low_outside_night_warning(&trajectory(blip, 3)), None);
    assert!(
        w.contains("below 3 µg/dL")
            && w.contains("19:30–04:00")
            && w.contains("at 10:00–12:00")
            && w.contains("on day 2,")
            && w.contains("lowest 2.0 µg/dL at 10:00 on day 2")
            && w.contains("in the daytime")
            && !w.contains("early morning"),
        "{w}"
    );
    // 2 µg/dL from 04:30 to 07:00 (before the first tablet is absorbed) is the early morning's,
    // and its advice is not another daytime dose.
    let morning = |t: f64| {
        if (1710.0..1860.0).contains(&t) {
            2.0
        } else {
            healthy_ug_dl(t)
        }
    };
    let w = low_outside_night_warning(&trajectory(morning, 3)).unwrap();
    assert!(
        w.contains("at 04:30–07:00")
            && w.contains("early morning")
            && !w.contains("in the daytime"),
        "{w}"
    );
}

#[tokio::test]
async fn answers_record_the_version_and_every_parameter_used() {
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 1, "compare": false,
               "sample_min": 60, "params": {"kappa": 0.8}, "dose_model": "oral"}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["hpa_version"], env!("CARGO_PKG_VERSION"));
    let p = &v["parameters"];
    assert_eq!(
        (p["kappa"].as_f64(), p["k0"].as_f64()),
        (Some(0.8), Some(43.809))
    );
    assert!(
        p["ka"].is_number() && p["F"].is_number() && p["delta"].is_number(),
        "{p}"
    );
    assert_eq!(v["settings"]["dose_model"], "oral");
    assert_eq!(v["settings"]["assay_noise_sd_ug_dl"], 0.0);
    let (s, v) = post("/api/simulate", json!({"patient": "secondary", "days": 1})).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["parameters"]["k0"], 0.12885);
    assert_eq!(v["hpa_version"], env!("CARGO_PKG_VERSION"));
}

#[tokio::test]
async fn the_favicon_is_served_so_loading_the_page_has_no_404() {
    for path in ["/favicon.svg", "/favicon.ico"] {
        let req = Request::builder().uri(path).body(Body::empty()).unwrap();
        let resp = router().oneshot(req).await.unwrap();
        assert_eq!(resp.status(), StatusCode::OK, "{path}");
        assert_eq!(resp.headers()["content-type"], "image/svg+xml", "{path}");
        let bytes = resp.into_body().collect().await.unwrap().to_bytes();
        assert!(bytes.starts_with(b"<svg"), "{path}");
    }
}
