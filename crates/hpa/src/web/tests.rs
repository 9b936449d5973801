//! API tests: the router answered in-process with `tower::ServiceExt::oneshot`.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use serde_json::{Value, json};
use tower::ServiceExt;

use super::test_requests::{call, post};

/// Assert a 400 naming `field`.
async fn bad(uri: &str, body: Value, field: &str) -> Value {
    let (s, v) = post(uri, body.clone()).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{body} -> {v}");
    assert_eq!(v["field"], field, "{body} -> {v}");
    assert!(v["error"].as_str().is_some_and(|e| !e.is_empty()), "{v}");
    v
}

#[tokio::test]
async fn presets_list_every_preset_with_parameter_ranges() {
    let (s, v, _) = call("GET", "/api/presets", None).await;
    assert_eq!(s, StatusCode::OK);
    let names: Vec<&str> = v["presets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "normal",
            "primary",
            "secondary",
            "primary-hc",
            "secondary-hc"
        ]
    );
    let primary = &v["presets"][1]["parameters"];
    let k0 = primary
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "k0")
        .unwrap();
    assert_eq!(k0["value"], 43.809);
    assert_eq!(k0["key"], true);
    let rho = primary
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "rho")
        .unwrap();
    assert_eq!(
        (rho["min"].as_f64(), rho["max"].as_f64()),
        (Some(0.0), Some(1.0))
    );
    assert_eq!(v["normal_ranges"]["cortisol_ug_dl"], json!([3.0, 25.0]));
    assert_eq!(v["normal_ranges"]["acth_pg_ml"], json!([5.0, 50.0]));
    assert_eq!(v["normal_ranges"]["crh_pg_ml"], json!([2.0, 28.0]));
    assert_eq!(v["regimens"][0]["daily_total_mg"], 20.0);
    let clinical = &v["controllers"][0];
    assert_eq!(clinical["name"], "clinical");
    assert_eq!(
        (
            clinical["daily_min_mg"].as_f64(),
            clinical["daily_max_mg"].as_f64()
        ),
        (Some(15.0), Some(25.0))
    );
    assert_eq!(clinical["dose_times"], json!(["07:30", "12:00", "17:00"]));
    assert_eq!(clinical["min_doses_per_day"], 2);
    assert_eq!(
        v["guideline"],
        json!({"daily_min_mg": 15.0, "daily_max_mg": 25.0, "min_doses_per_day": 2})
    );
    let rec = &v["controllers"][1];
    assert!(rec["min_doses_per_day"].is_null(), "{rec}");
    assert_eq!(rec["name"], "recommended");
    assert_eq!(rec["max_dose_mg"], 15.0);
    assert_eq!(rec["daily_max_mg"], 30.0);
    assert_eq!(rec["dose_times"], json!(["08:00", "14:00", "20:00"]));
    assert_eq!(v["controllers"][2]["name"], "paper");
}

#[tokio::test]
async fn simulate_minimal_request_uses_cli_defaults() {
    let (s, v) = post("/api/simulate", json!({"patient": "primary"})).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["days"], 6);
    assert_eq!(v["dose_model"], "bolus");
    // 6 days sampled every minute, both ends included.
    assert_eq!(
        v["trajectory"]["t_min"].as_array().unwrap().len(),
        6 * 1440 + 1
    );
    assert_eq!(v["daily_totals_mg"], json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
}

#[tokio::test]
async fn simulate_regimen_gives_schedule_totals_and_the_bolus_jump() {
    let (s, v) = post(
        "/api/simulate",
        json!({"patient": "primary", "regimen": [{"clock": "08:00", "dose_mg": 15}],
               "doses": [{"day": 2, "clock": "14:00", "dose_mg": 5}],
               "days": 2, "sample_min": 10}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["daily_totals_mg"], json!([15.0, 20.0]));
    let sched = v["schedule"].as_array().unwrap();
    assert_eq!(sched.len(), 3);
    assert_eq!(sched[0]["clock"], "08:00");
    assert_eq!(sched[0]["tablets"], "1½ × 10 mg");
    assert_eq!(sched[2]["day"], 2);
    assert_eq!(sched[2]["tablets"], "1 × 5 mg");
    // kappa = 1 µg/dL per mg: the 08:00 sample carries the dose and cortisol jumped by 15.
    let t = v["trajectory"]["t_min"].as_array().unwrap();
    let i = t.iter().position(|x| x == 480.0).unwrap();
    let c = v["trajectory"]["cortisol"].as_array().unwrap();
    let jump = c[i].as_f64().unwrap() - c[i - 1].as_f64().unwrap();
    assert!((jump - 15.0).abs() < 0.2, "jump {jump}");
    assert_eq!(v["trajectory"]["dose_mg"][i], 15.0);
}

#[tokio::test]
async fn simulate_compares_measurements_with_the_prediction() {
    let (s, v) = post(
        "/api/simulate",
        json!({"patient": "primary", "regimen": "hc20", "days": 2,
               "measurements": [{"day": 1, "clock": "09:00", "cortisol_ug_dl": 45.0},
                                {"day": 2, "clock": "09:00", "cortisol_ug_dl": 10.0}]}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let m = &v["measurements"];
    assert_eq!(m["points"].as_array().unwrap().len(), 2);
    let p0 = &m["points"][0];
    let diff = p0["measured_ug_dl"].as_f64().unwrap() - p0["predicted_ug_dl"].as_f64().unwrap();
    assert!(diff > 30.0, "{m}");
    assert!(m["rmse_ug_dl"].as_f64().unwrap() > 20.0);
    assert!(
        v["warnings"][0].as_str().unwrap().contains("may not fit"),
        "{v}"
    );
}

#[tokio::test]
async fn bad_fields_are_named() {
    let u = "/api/simulate";
    bad(u, json!({"patient": "tertiary"}), "patient").await;
    bad(u, json!({}), "patient").await;
    bad(u, json!({"patient": "primary", "days": 0}), "days").await;
    bad(u, json!({"patient": "primary", "days": 15}), "days").await;
    bad(u, json!({"patient": "primary", "days": -1}), "days").await;
    bad(u, json!({"patient": "primary", "days": "six"}), "days").await;
    bad(
        u,
        json!({"patient": "primary", "sample_min": 0.01}),
        "sample_min",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "params": {"k9": 1.0}}),
        "params.k9",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "params": {"rho": 2.0}}),
        "params.rho",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "params": {"k0": "x"}}),
        "params.k0",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "regimen": "08:00=abc"}),
        "regimen",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "regimen": [{"clock": "25:00", "dose_mg": 5}]}),
        "regimen[0].clock",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "doses": [{"day": 9, "clock": "08:00", "dose_mg": 5}], "days": 2}),
        "doses[0].day",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "doses": [{"day": 1, "clock": "08:00", "dose_mg": 1e6}]}),
        "doses[0].dose_mg",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "measurements": [{"day": 1, "clock": "08:00", "cortisol_ug_dl": -1}]}),
        "measurements[0].cortisol_ug_dl",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "dose_model": "iv"}),
        "dose_model",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "initial": "now"}),
        "initial",
    )
    .await;
    bad(
        u,
        json!({"patient": "primary", "initial": [1.0, -2.0, 3.0]}),
        "initial",
    )
    .await;
    let v = bad(u, json!({"patient": "primary", "colour": "red"}), "colour").await;
    assert!(
        v["error"].as_str().unwrap().contains("unknown field"),
        "{v}"
    );
    bad(
        u,
        json!({"patient": "primary", "doses": [{"day": 1, "clock": "08:00", "dose_mg": 5, "x": 1}]}),
        "doses[0].x",
    )
    .await;
}

#[tokio::test]
async fn malformed_json_and_empty_bodies_are_400_json() {
    for body in ["{", "", "[1,2]", "null", "{\"patient\": \"primary\",}"] {
        let (s, v, ctype) = call("POST", "/api/simulate", Some(body.into())).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{body:?} -> {v}");
        assert!(ctype.starts_with("application/json"), "{body:?}");
        assert!(v["error"].is_string(), "{body:?} -> {v}");
    }
}

#[tokio::test]
async fn bodies_over_the_limit_are_413_json() {
    let big = format!(
        "{{\"patient\": \"primary\", \"pad\": \"{}\"}}",
        "x".repeat(super::MAX_BODY_BYTES)
    );
    let (s, v, _) = call("POST", "/api/simulate", Some(big)).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);
    assert!(v["error"].as_str().unwrap().contains("too large"), "{v}");
}

#[tokio::test]
async fn regimens_of_more_than_48_doses_a_day_are_refused_in_either_form() {
    // One dose a minute: in text form it once slipped past the list form's limit.
    let text: Vec<String> = (0..1440)
        .map(|m| format!("{:02}:{:02}=0.1", m / 60, m % 60))
        .collect();
    let v = bad(
        "/api/simulate",
        json!({"patient": "primary", "regimen": text.join(",")}),
        "regimen",
    )
    .await;
    assert!(v["error"].as_str().unwrap().contains("1440 doses"), "{v}");
    bad(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "current_regimen": text[..49].join(",")}),
        "current_regimen",
    )
    .await;
    // 48 tenths of a mg make a daily total of 4.8 mg exactly as shown, not 4.799999….
    let (s, v) = post(
        "/api/simulate",
        json!({"patient": "primary", "regimen": text[..48].join(","), "days": 1, "sample_min": 60}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["daily_totals_mg"], json!([4.8]));
}

#[tokio::test]
async fn lists_longer_than_the_limit_are_refused() {
    let doses: Vec<Value> = (0..1500)
        .map(|_| json!({"day": 1, "clock": "08:00", "dose_mg": 0}))
        .collect();
    bad(
        "/api/simulate",
        json!({"patient": "primary", "doses": doses}),
        "doses",
    )
    .await;
}

#[tokio::test]
async fn wrong_methods_and_paths_answer_json() {
    let (s, v, _) = call("GET", "/api/simulate", None).await;
    assert_eq!(s, StatusCode::METHOD_NOT_ALLOWED);
    assert!(v["error"].is_string());
    let (s, v, _) = call("GET", "/api/nothing", None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    assert!(v["error"].is_string());
}

#[tokio::test]
async fn the_api_root_is_not_an_endpoint_and_answers_404_json() {
    for method in ["GET", "POST"] {
        let (s, v, ctype) = call(method, "/api", None).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{method} /api -> {v}");
        assert!(ctype.starts_with("application/json"));
        assert!(v["error"].as_str().unwrap().contains("/api/presets"), "{v}");
    }
}

#[tokio::test]
async fn the_page_and_its_assets_are_embedded() {
    for (path, ctype) in [
        ("/", "text/html"),
        ("/app.js", "text/javascript"),
        ("/style.css", "text/css"),
        ("/vendor/uPlot.iife.min.js", "text/javascript"),
        ("/vendor/uPlot.min.css", "text/css"),
    ] {
        let (s, v, c) = call("GET", path, None).await;
        assert_eq!(s, StatusCode::OK, "{path}");
        assert!(c.starts_with(ctype), "{path}: {c}");
        assert!(!v.as_str().unwrap().is_empty(), "{path}");
    }
    let (s, _, _) = call("GET", "/secret.txt", None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

#[test]
fn vendored_uplot_is_the_locked_version() {
    let lock: Value = serde_json::from_str(include_str!("../../../../web/package-lock.json"))
        .expect("web/package-lock.json is JSON");
    let version = lock["packages"]["node_modules/uplot"]["version"]
        .as_str()
        .expect("uplot is locked");
    let js = include_str!("static/vendor/uPlot.iife.min.js");
    let banner = js.lines().next().unwrap_or_default();
    assert_eq!(
        banner,
        format!("/*! https://github.com/leeoniya/uPlot (v{version}) */"),
        "run `npm ci && npm run vendor` in web/"
    );
}

#[tokio::test]
async fn recommend_minimal_request_works_as_is_and_keeps_every_limit() {
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["days"], 6);
    // The clinical design by default: its guideline limits, doses on waking, at lunch and in
    // the late afternoon.
    assert_eq!(v["settings"]["preset"], "clinical");
    assert_eq!(
        v["settings"]["dose_times"],
        json!(["07:30", "12:00", "17:00"])
    );
    let sched = v["schedule"].as_array().unwrap();
    assert_eq!(sched.len(), 18, "three opportunities a day for 6 days");
    for d in sched {
        let mg = d["dose_mg"].as_f64().unwrap();
        assert!(
            (0.0..=20.0).contains(&mg) && (mg / 2.5).fract() == 0.0,
            "{d}"
        );
        assert!(d["tablets"].is_string(), "{d}");
    }
    let days = v["days_summary"].as_array().unwrap();
    assert_eq!(days.len(), 6);
    for (i, d) in days.iter().enumerate() {
        let total: f64 = sched
            .iter()
            .filter(|s| s["day"] == i as u64 + 1)
            .map(|s| s["dose_mg"].as_f64().unwrap())
            .sum();
        assert_eq!(d["total_mg"].as_f64().unwrap(), total);
        assert!((15.0..=25.0).contains(&total), "{total}");
    }
    let tr = &v["trajectory"];
    assert_eq!(tr["t_min"].as_array().unwrap().len(), 6 * 1440 + 1);
    assert_eq!(tr["reference"][100], 10.0);
    let names: Vec<&str> = v["comparison"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["hc20", "hc25"]);
    // The plan spends no more of the waking day below 3 µg/dL than either standard regimen.
    let low = |c: &Value| c["clinical"]["waking_time_below_3"].as_f64().unwrap();
    for c in v["comparison"].as_array().unwrap() {
        assert!(low(&v) <= low(c), "{} vs {c}", v["clinical"]);
    }
    assert!(!v["assumptions"].as_array().unwrap().is_empty());
}

#[tokio::test]
async fn recommend_takes_every_kind_of_goal() {
    for (reference, kind) in [
        (json!("sin"), "sin"),
        (json!("healthy"), "healthy"),
        (json!("12.5"), "constant"),
        (json!([[0, 6], [480, 14], [1200, 8]]), "table"),
    ] {
        let (s, v) = post(
            "/api/recommend",
            json!({"patient": "secondary", "reference": reference, "days": 2,
                   "compare": false, "sample_min": 30, "dose_step_mg": 2.5}),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{reference}: {v}");
        assert_eq!(v["goal"]["kind"], kind);
        assert_eq!(v["comparison"], json!([]));
        assert_eq!(
            v["trajectory"]["t_min"].as_array().unwrap().len(),
            2 * 48 + 1
        );
        for d in v["schedule"].as_array().unwrap() {
            let mg = d["dose_mg"].as_f64().unwrap();
            assert_eq!((mg / 2.5).fract(), 0.0, "{d}");
        }
    }
}

#[tokio::test]
async fn recommend_says_when_the_goal_is_not_reachable() {
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 15, "days": 2, "compare": false}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["feasible"], false);
    let w = v["warnings"].as_array().unwrap();
    assert!(
        w.iter()
            .any(|w| w.as_str().unwrap().contains("not reachable")),
        "{v}"
    );
    assert!(v["highest_sustainable_ug_dl"].as_f64().unwrap() < 15.0);
}

#[tokio::test]
async fn recommend_compares_measurements_with_the_current_regimen() {
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 2, "current_regimen": "hc25",
               "measurements": [{"day": 1, "clock": "10:00", "cortisol_ug_dl": 12.0}]}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let m = &v["measurements"];
    assert_eq!(m["compared_with"], "Standard 25 mg/day (15/5/5 mg)");
    assert_eq!(m["points"][0]["clock"], "10:00");
    assert!(
        m["points"][0]["predicted_ug_dl"].as_f64().unwrap() > 5.0,
        "{m}"
    );
}

#[tokio::test]
async fn recommend_measurements_never_change_the_schedule_and_suggest_no_kappa() {
    // Twice the predicted cortisol an hour after the morning doses: only a warning.
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 2, "compare": false,
               "measurements": [{"day": 1, "clock": "09:00", "cortisol_ug_dl": 22.0},
                                {"day": 2, "clock": "09:00", "cortisol_nmol_l": 607.0}]}),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "mixed units are refused: {v}");
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 2, "compare": false,
               "measurements": [{"day": 1, "clock": "09:00", "cortisol_nmol_l": 607.0},
                                {"day": 2, "clock": "09:00", "cortisol_nmol_l": 607.0}]}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let m = &v["measurements"];
    assert!(m.get("kappa_fit").is_none(), "{m}");
    assert!((m["points"][0]["measured_ug_dl"].as_f64().unwrap() - 22.0).abs() < 0.01);
    let (_, plain) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 2, "compare": false}),
    )
    .await;
    assert_eq!(v["schedule"], plain["schedule"]);
}

/// A day curve on day 2 of hc20 in nmol/L for a patient with a 1.6-h half-life and 2 µg/dL per
/// mg (a Dop853 solve on a 5-minute grid).
fn day_curve_nmol() -> Vec<Value> {
    use hpa_core::design::equilibrium::equilibrium;
    use hpa_core::dosing::{DoseModel, Regimen};
    use hpa_core::patient::{Patient, Preset};
    use hpa_core::plant::simulate::{Method, Plant, PlantState, simulate};
    let mut p = Patient::preset(Preset::Primary);
    p.set_param("w3", std::f64::consts::LN_2 / 96.0).unwrap();
    p.set_param("kappa", 2.0).unwrap();
    let mut plant = Plant::new(&p, DoseModel::Bolus);
    plant.options.method = Method::Dop853;
    plant.options.rtol = 1e-12;
    let x0 = PlantState::new(equilibrium(&p).unwrap().state);
    let tr = simulate(&plant, x0, &Regimen::hc20().events(2), 2880.0, 5.0).unwrap();
    [
        "07:30", "09:00", "10:00", "12:00", "13:30", "15:00", "17:00", "19:30", "22:00",
    ]
    .iter()
    .map(|c| {
        let t = 1440.0 + hpa_core::dosing::parse_clock(c).unwrap();
        let row = tr.t_min.iter().position(|x| *x == t).unwrap();
        json!({"day": 2, "clock": c, "cortisol_nmol_l": tr.x[row][2] * 27.59})
    })
    .collect()
}

#[tokio::test]
async fn fit_answers_fit_json_with_params_and_curves_that_recommend_accepts() {
    let t0 = std::time::Instant::now();
    let (s, v) = post(
        "/api/fit",
        json!({"patient": "primary", "regimen": [{"clock": "08:00", "dose_mg": 12},
               {"clock": "14:00", "dose_mg": 4}, {"clock": "20:00", "dose_mg": 4}],
               "measurements": day_curve_nmol()}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    eprintln!(
        "/api/fit answered in {:.2} s (debug build)",
        t0.elapsed().as_secs_f64()
    );
    for k in [
        "parameters",
        "half_life_min",
        "correlation",
        "objective",
        "rmse_ug_dl",
        "n_measurements",
        "converged",
        "warnings",
        "residuals",
        "params",
        "curves",
    ] {
        assert!(!v[k].is_null(), "{k} missing: {v}");
    }
    assert_eq!(v["days"], 2);
    assert_eq!(
        v["implausible"],
        json!([]),
        "a 1.6-h half-life is plausible: {v}"
    );
    let hl = v["half_life_min"].as_f64().unwrap();
    assert!((hl / 96.0 - 1.0).abs() < 0.05, "{hl}");
    assert_eq!(v["params"]["w3"], v["parameters"]["w3"]["estimate"]);
    assert_eq!(v["residuals"][1]["time"], "09:00");
    let c = &v["curves"];
    let n = c["t_min"].as_array().unwrap().len();
    assert_eq!(n, 289);
    for k in [
        "fitted_ug_dl",
        "population_ug_dl",
        "p05_ug_dl",
        "p95_ug_dl",
        "clock",
    ] {
        assert_eq!(c[k].as_array().unwrap().len(), n, "{k}");
    }
    // Plan from the fitted patient, from the steady state of its current regimen.
    let (s, r) = post(
        "/api/recommend",
        json!({"patient": "primary", "params": v["params"], "reference": 5, "days": 1,
               "compare": false, "start": "current_regimen", "current_regimen": "hc20"}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert!(r.get("posterior").is_none(), "no posterior unless asked");
    // The same plan on the fit's posterior draws: an ordered band and probabilities.
    let posterior = json!({"patient": v["patient"], "dose_model": v["dose_model"],
                           "parameters": v["parameters"], "correlation": v["correlation"]});
    let (s, r) = post(
        "/api/recommend",
        json!({"patient": "primary", "params": v["params"], "reference": 5, "days": 2,
               "compare": false, "start": "current_regimen", "current_regimen": "hc20",
               "posterior": posterior}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let p = &r["posterior"];
    assert_eq!(p["draws"], 200, "{p}");
    let pb = p["probability_below_3_ug_dl"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&pb), "{p}");
    let band = &p["band"];
    let col = |k: &str| -> Vec<f64> {
        band[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (t, lo, mid, hi) = (
        col("t_min"),
        col("p05_ug_dl"),
        col("p50_ug_dl"),
        col("p95_ug_dl"),
    );
    assert_eq!(t.len(), 2 * 288 + 1);
    assert!((0..t.len()).all(|i| lo[i] <= mid[i] && mid[i] <= hi[i]));
    assert!(
        (0..t.len()).any(|i| hi[i] > lo[i] * 1.05),
        "the band has a width"
    );
}

/// A posterior with a 0.001 % spread collapses onto the patient: the band's median is the
/// closed loop's own cortisol (simulated by the loop, not by the evaluation on the draws).
#[tokio::test]
async fn recommend_posterior_band_collapses_onto_the_plan_for_a_tiny_spread() {
    let posterior = json!({"patient": "primary", "dose_model": "bolus",
        "parameters": {"w3": {"estimate": 0.00722, "rse_percent": 0.001},
                       "kappa": {"estimate": 2.0, "rse_percent": 0.001}},
        "correlation": {"w3": {"w3": 1.0, "kappa": 0.0}, "kappa": {"w3": 0.0, "kappa": 1.0}}});
    let (s, r) = post(
        "/api/recommend",
        json!({"patient": "primary", "params": {"w3": 0.00722, "kappa": 2.0}, "reference": 5,
               "days": 1, "compare": false, "sample_min": 5, "posterior": posterior}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let band = &r["posterior"]["band"];
    let tr = &r["trajectory"];
    let mut compared = 0;
    for (i, t) in tr["t_min"].as_array().unwrap().iter().enumerate() {
        // At a bolus the two samplings may sit on either side of the jump.
        let dosed = tr["dose_mg"][i].as_f64().unwrap() > 0.0;
        let Some(j) = band["t_min"]
            .as_array()
            .unwrap()
            .iter()
            .position(|x| x == t)
        else {
            continue;
        };
        if dosed {
            continue;
        }
        let want = tr["cortisol"][i].as_f64().unwrap();
        let got = band["p50_ug_dl"][j].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 0.01 * want.max(1.0),
            "t {t}: {got} vs {want}"
        );
        compared += 1;
    }
    assert!(compared > 250, "{compared}");
    assert_eq!(r["posterior"]["probability_above_25_ug_dl"], 0.0);
    bad(
        "/api/recommend",
        json!({"patient": "primary", "reference": 5, "posterior": {"parameters": {}}}),
        "posterior",
    )
    .await;
    // The same posterior for a patient it does not describe (the preset's kappa, another dose
    // model, another preset) is refused, naming what differs.
    for (patient, params, dose_model, needle) in [
        ("primary", json!({"w3": 0.00722}), "bolus", "kappa"),
        (
            "primary",
            json!({"w3": 0.00722, "kappa": 2.0}),
            "oral",
            "dose model",
        ),
        (
            "secondary",
            json!({"w3": 0.00722, "kappa": 2.0}),
            "bolus",
            "`secondary`",
        ),
    ] {
        let (s, r) = post(
            "/api/recommend",
            json!({"patient": patient, "params": params, "dose_model": dose_model,
                   "reference": 5, "days": 1, "posterior": posterior}),
        )
        .await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{r}");
        assert_eq!(r["field"], "posterior", "{r}");
        assert!(r["error"].as_str().unwrap().contains(needle), "{r}");
    }
}

#[tokio::test]
async fn fit_bad_fields_are_named() {
    let u = "/api/fit";
    let curve = day_curve_nmol();
    let base = |extra: Value| {
        let mut b = json!({"patient": "primary", "regimen": "hc20", "measurements": curve});
        for (k, v) in extra.as_object().unwrap() {
            b[k] = v.clone();
        }
        b
    };
    let mut no_history = base(json!({}));
    no_history.as_object_mut().unwrap().remove("regimen");
    bad(u, no_history, "regimen").await;
    bad(u, base(json!({"fit": ["w3", "k9"]})), "fit").await;
    bad(u, base(json!({"fit": ["w3", "w3"]})), "fit").await;
    bad(u, base(json!({"assay_cv": 0})), "assay_cv").await;
    bad(u, base(json!({"days": 1})), "measurements[0].day").await;
    let two = json!([{"day": 1, "clock": "09:00", "cortisol_ug_dl": 10.0},
                     {"day": 1, "clock": "10:00", "cortisol_ug_dl": 8.0}]);
    bad(u, base(json!({"measurements": two})), "measurements").await;
    let nmol_as_ug = json!([{"day": 1, "clock": "09:00", "cortisol_ug_dl": 450.0}]);
    bad(
        u,
        base(json!({"measurements": nmol_as_ug})),
        "measurements[0].cortisol_ug_dl",
    )
    .await;
    let both =
        json!([{"day": 1, "clock": "09:00", "cortisol_ug_dl": 4.0, "cortisol_nmol_l": 110.0}]);
    bad(u, base(json!({"measurements": both})), "measurements[0]").await;
    let ug_as_nmol = json!([{"day": 1, "clock": "09:00", "cortisol_nmol_l": 18.0},
                            {"day": 1, "clock": "10:00", "cortisol_nmol_l": 9.0},
                            {"day": 1, "clock": "12:00", "cortisol_nmol_l": 4.0}]);
    let v = bad(u, base(json!({"measurements": ug_as_nmol})), "measurements").await;
    assert!(
        v["error"].as_str().unwrap().contains("cortisol_ug_dl"),
        "{v}"
    );
}

#[tokio::test]
async fn recommend_bad_fields_are_named() {
    let u = "/api/recommend";
    let base = |extra: Value| {
        let mut b = json!({"patient": "primary", "reference": 10});
        for (k, v) in extra.as_object().unwrap() {
            b[k] = v.clone();
        }
        b
    };
    bad(u, json!({"patient": "primary"}), "reference").await;
    bad(u, json!({"reference": 10}), "patient").await;
    bad(u, base(json!({"reference": "abc"})), "reference").await;
    bad(u, base(json!({"reference": -3})), "reference").await;
    bad(
        u,
        base(json!({"reference": [[600, 5], [300, 6]]})),
        "reference",
    )
    .await;
    bad(u, base(json!({"reference": {"level": 10}})), "reference").await;
    bad(u, base(json!({"dose_step_mg": 3})), "dose_step_mg").await;
    bad(u, base(json!({"max_dose_mg": -1})), "max_dose_mg").await;
    bad(u, base(json!({"daily_max_mg": 1000})), "daily_max_mg").await;
    bad(u, base(json!({"dose_times": "8h"})), "dose_times").await;
    bad(u, base(json!({"dose_times": ["08:30"]})), "dose_times").await;
    bad(u, base(json!({"dose_times": []})), "dose_times").await;
    bad(u, base(json!({"days": 15})), "days").await;
    bad(u, base(json!({"horizon": 1000})), "horizon").await;
    bad(u, base(json!({"control_horizon": 0})), "control_horizon").await;
    bad(u, base(json!({"ts_min": 7})), "ts_min").await;
    bad(u, base(json!({"preset": "best"})), "preset").await;
    bad(u, base(json!({"quantize": "floor"})), "quantize").await;
    bad(u, base(json!({"sample_min": 0})), "sample_min").await;
    bad(u, base(json!({"params": {"kappa": 0}})), "params.kappa").await;
    bad(
        u,
        base(json!({"current_regimen": "hc30"})),
        "current_regimen",
    )
    .await;
    bad(u, base(json!({"weight_kg": 70})), "weight_kg").await;
}

#[test]
fn day_lists_collapse_runs() {
    use super::warnings::days_text;
    assert_eq!(days_text(&[1, 2, 3, 5]), "1–3, 5");
    assert_eq!(days_text(&[1, 2]), "1, 2");
    assert_eq!(days_text(&[4]), "4");
    assert_eq!(days_text(&[]), "");
}

fn test_state(queue_ms: u64, compute_ms: u64, slots: usize) -> super::AppState {
    super::AppState {
        slots: std::sync::Arc::new(tokio::sync::Semaphore::new(slots)),
        queue_timeout: std::time::Duration::from_millis(queue_ms),
        compute_timeout: std::time::Duration::from_millis(compute_ms),
        stop: Default::default(),
    }
}

#[tokio::test]
async fn a_computation_over_the_time_limit_answers_503() {
    let state = test_state(1000, 50, 1);
    let r = super::compute(&state, || {
        std::thread::sleep(std::time::Duration::from_millis(300));
        Ok(())
    })
    .await;
    let e = r.unwrap_err();
    assert_eq!(e.status, StatusCode::SERVICE_UNAVAILABLE);
    assert!(e.error.contains("longer than"), "{}", e.error);
}

/// A computation that checks its token (as the integrators and the fit do) stops when its
/// request times out, so its slot is free again at once, not when the work would have ended.
#[tokio::test]
async fn a_timed_out_computation_is_cancelled_and_frees_its_slot() {
    let state = test_state(5000, 100, 1);
    let started = std::time::Instant::now();
    let stopped = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let seen = stopped.clone();
    let e = super::compute(&state, move || {
        // Ten minutes of work unless cancelled.
        while started.elapsed() < std::time::Duration::from_secs(600) {
            if hpa_core::cancel::check().is_err() {
                seen.store(true, std::sync::atomic::Ordering::SeqCst);
                return Err(super::ApiError::field("measurements", "stopped"));
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        Ok(())
    })
    .await
    .unwrap_err();
    assert_eq!(e.status, StatusCode::SERVICE_UNAVAILABLE);
    assert!(e.error.contains("was stopped"), "{}", e.error);
    // The next request gets the one slot (it waits at most for the loop's next check).
    assert_eq!(super::compute(&state, || Ok(7)).await.unwrap(), 7);
    assert!(stopped.load(std::sync::atomic::Ordering::SeqCst));
    assert!(started.elapsed() < std::time::Duration::from_secs(60));
    // The server's stop token cancels a running computation the same way.
    let state = test_state(5000, 600_000, 1);
    let stop = state.stop_token();
    let running = tokio::spawn({
        let state = state.clone();
        async move {
            super::compute(&state, || {
                while hpa_core::cancel::check().is_ok() {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                Ok(())
            })
            .await
        }
    });
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    stop.cancel();
    let e = running.await.unwrap().unwrap_err();
    assert!(e.error.contains("stopping"), "{}", e.error);
}

#[tokio::test]
async fn a_request_waits_for_a_slot_then_gives_up_with_503() {
    let state = test_state(50, 5000, 1);
    let busy = state.clone();
    let long = tokio::spawn(async move {
        super::compute(&busy, || {
            std::thread::sleep(std::time::Duration::from_millis(400));
            Ok(1)
        })
        .await
    });
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    let e = super::compute(&state, || Ok(2)).await.unwrap_err();
    assert_eq!(e.status, StatusCode::SERVICE_UNAVAILABLE);
    assert!(e.error.contains("busy"), "{}", e.error);
    assert_eq!(long.await.unwrap().unwrap(), 1);
    // The slot is free again.
    assert_eq!(super::compute(&state, || Ok(3)).await.unwrap(), 3);
}

#[tokio::test]
async fn a_panic_in_a_computation_answers_500_json() {
    let state = test_state(1000, 1000, 1);
    let e = super::compute::<(), _>(&state, || panic!("boom"))
        .await
        .unwrap_err();
    assert_eq!(e.status, StatusCode::INTERNAL_SERVER_ERROR);
    assert!(!e.error.contains("boom"), "no internals leak: {}", e.error);
}

#[tokio::test]
async fn a_panic_in_a_handler_answers_500_json() {
    let routes = super::routes().route(
        "/panic",
        axum::routing::get(|| async {
            if true {
                panic!("boom");
            }
        }),
    );
    let app = super::with_layers(routes, test_state(1000, 1000, 1));
    let resp = app
        .oneshot(Request::get("/panic").body(Body::empty()).unwrap())
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::INTERNAL_SERVER_ERROR);
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    let v: Value = serde_json::from_slice(&bytes).unwrap();
    assert!(
        v["error"].as_str().unwrap().contains("internal error"),
        "{v}"
    );
}

#[tokio::test]
async fn recommend_body_over_the_limit_is_413() {
    let points: Vec<Value> = (0..50_000)
        .map(|i| json!([i as f64 * 0.02, 10.0]))
        .collect();
    let body = json!({"patient": "primary", "reference": points}).to_string();
    assert!(body.len() > super::MAX_BODY_BYTES);
    let (s, v, _) = call("POST", "/api/recommend", Some(body)).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE, "{v}");
}

#[tokio::test]
async fn recommend_can_start_from_the_current_regimen() {
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 1, "compare": false,
               "start": "current_regimen", "current_regimen": "hc25", "sample_min": 60}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["settings"]["start"], "current_regimen");
    // Untreated primary AI has cortisol near 0.55 µg/dL at 00:00; after six days on
    // 15/5/5 mg the 20:00 dose still leaves several µg/dL at midnight.
    let c0 = v["trajectory"]["cortisol"][0].as_f64().unwrap();
    assert!(c0 > 3.0, "{c0}");
    bad(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "start": "now"}),
        "start",
    )
    .await;
}

#[test]
fn only_loopback_host_names_pass_the_rebinding_guard() {
    use super::loopback_host;
    for ok in [
        None,
        Some("localhost"),
        Some("localhost:8080"),
        Some("LOCALHOST:1"),
        Some("127.0.0.1:8080"),
        Some("127.1.2.3"),
        Some("[::1]:8080"),
        Some("[::1]"),
        Some("[::ffff:127.0.0.1]:8080"),
    ] {
        assert!(loopback_host(ok), "{ok:?}");
    }
    // An IPv4-mapped loopback address is loopback: binding it keeps the rebinding guard on.
    let mapped: std::net::IpAddr = "::ffff:127.0.0.1".parse().unwrap();
    assert!(!mapped.is_loopback(), "std does not count it");
    assert!(super::is_loopback(mapped));
    assert!(!super::is_loopback("::ffff:10.0.0.1".parse().unwrap()));
    for bad in [
        Some("evil.example:8080"),
        Some("localhost.evil.example"),
        Some("10.0.0.1:8080"),
        Some("127.0.0.1.evil.example"),
        Some(""),
        Some("\u{fffd}"),
        Some("[::1]evil"),
        Some("[::1]evil:80"),
        Some("[::1]:80x"),
        Some("localhost:"),
        Some("localhost:8080:1"),
        Some("local host"),
        Some("[127.0.0.1]"),
    ] {
        assert!(!loopback_host(bad), "{bad:?}");
    }
}

/// Answer one request built by `build` (the router of a loopback server).
async fn raw(build: axum::http::request::Builder, body: &str) -> (StatusCode, Value) {
    let req = build.body(Body::from(body.to_string())).unwrap();
    let resp = super::app_for(std::net::Ipv4Addr::LOCALHOST.into())
        .oneshot(req)
        .await
        .unwrap();
    let status = resp.status();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}

fn post_with(ctype: Option<&str>) -> axum::http::request::Builder {
    let b = Request::builder()
        .method("POST")
        .uri("/api/simulate")
        .header("host", "127.0.0.1:8080");
    match ctype {
        Some(c) => b.header("content-type", c),
        None => b,
    }
}

const SMALL: &str = r#"{"patient": "primary", "days": 1, "sample_min": 60}"#;

#[tokio::test]
async fn only_json_bodies_are_read_other_content_types_are_415() {
    for ctype in [
        Some("text/plain"),
        Some("application/x-www-form-urlencoded"),
        Some("multipart/form-data; boundary=x"),
        Some("application/jsonx"),
        None,
    ] {
        let (s, v) = raw(post_with(ctype), SMALL).await;
        assert_eq!(s, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{ctype:?} -> {v}");
        assert!(
            v["error"].as_str().unwrap().contains("application/json"),
            "{v}"
        );
    }
    for ctype in [
        "application/json",
        "Application/JSON",
        "application/json; charset=utf-8",
    ] {
        let (s, v) = raw(post_with(Some(ctype)), SMALL).await;
        assert_eq!(s, StatusCode::OK, "{ctype} -> {v}");
    }
}

#[tokio::test]
async fn trailing_data_after_the_json_object_is_400() {
    for body in [
        format!("{SMALL} x"),
        format!("{SMALL}{{\"patient\": \"secondary\"}}"),
        format!("{SMALL}]"),
    ] {
        let (s, v) = raw(post_with(Some("application/json")), &body).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{body} -> {v}");
        assert!(
            v["error"]
                .as_str()
                .unwrap()
                .contains("after the JSON object"),
            "{v}"
        );
    }
    let (s, _) = raw(post_with(Some("application/json")), &format!("{SMALL} \n")).await;
    assert_eq!(s, StatusCode::OK);
}

#[tokio::test]
async fn malformed_or_repeated_host_headers_are_refused() {
    let get = |hosts: &[&str]| {
        let mut b = Request::builder().method("GET").uri("/api/presets");
        for h in hosts {
            b = b.header("host", *h);
        }
        b
    };
    let (s, _) = raw(get(&["127.0.0.1:8080"]), "").await;
    assert_eq!(s, StatusCode::OK);
    for hosts in [
        &["127.0.0.1:8080", "127.0.0.1:8080"][..],
        &["localhost", "evil.example"][..],
        &["[::1]evil"][..],
        &["local host"][..],
    ] {
        let (s, v) = raw(get(hosts), "").await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{hosts:?} -> {v}");
        assert!(v["error"].as_str().unwrap().contains("Host"), "{v}");
    }
    // Well-formed but not loopback: the rebinding guard's 421.
    let (s, _) = raw(get(&["evil.example"]), "").await;
    assert_eq!(s, StatusCode::MISDIRECTED_REQUEST);
}

#[tokio::test]
async fn missing_and_mistyped_fields_are_named_by_their_full_path() {
    let v = bad(
        "/api/simulate",
        json!({"patient": "primary", "measurements": [{"clock": "08:00", "cortisol_ug_dl": 5}]}),
        "measurements[0].day",
    )
    .await;
    assert!(v["error"].as_str().unwrap().contains("`day`"), "{v}");
    bad(
        "/api/simulate",
        json!({"patient": "primary", "doses": [{"day": 1, "clock": "08:00", "dose_mg": 5},
                                                {"day": "two", "clock": "08:00", "dose_mg": 5}]}),
        "doses[1].day",
    )
    .await;
    bad(
        "/api/simulate",
        json!({"patient": "primary", "doses": [{"day": 1, "clock": "08:00", "dose_mg": 5, "x": 1}]}),
        "doses[0].x",
    )
    .await;
    bad("/api/simulate", json!({"days": 2}), "patient").await;
}

#[tokio::test]
async fn every_list_at_its_limit_fits_in_the_body_limit() {
    use super::request::MAX_LIST_ITEMS;
    let n = MAX_LIST_ITEMS;
    // Wide numbers and pretty printing: a generous estimate of what a client sends.
    let doses: Vec<Value> = (0..n)
        .map(|i| json!({"day": 1 + i / 240, "clock": format!("{:02}:{:02}", (i % 240) / 10, (i % 10) * 6), "dose_mg": 0.123456789}))
        .collect();
    let measurements: Vec<Value> = (0..n)
        .map(|i| json!({"day": 1 + i / 240, "clock": format!("{:02}:{:02}", (i % 240) / 10, (i % 10) * 6), "cortisol_ug_dl": 10.123456789}))
        .collect();
    let points: Vec<Value> = (0..n)
        .map(|i| json!([i as f64 + 0.123456789, 10.123456789]))
        .collect();
    let body = json!({"patient": "primary", "days": 6, "sample_min": 60,
                      "doses": doses, "measurements": measurements, "reference": points});
    let text = serde_json::to_string_pretty(&body).unwrap();
    assert!(
        text.len() < super::MAX_BODY_BYTES,
        "{} bytes for every list at its limit, body limit {}",
        text.len(),
        super::MAX_BODY_BYTES
    );
    // The same request with one list item too many is refused by name (400), never as 413.
    let mut over = body.clone();
    over["doses"]
        .as_array_mut()
        .unwrap()
        .push(json!({"day": 1, "clock": "08:00", "dose_mg": 0}));
    over.as_object_mut().unwrap().remove("reference");
    let text = serde_json::to_string_pretty(&over).unwrap();
    assert!(text.len() < super::MAX_BODY_BYTES);
    let (s, v, _) = call("POST", "/api/simulate", Some(text)).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
    assert_eq!(v["field"], "doses", "{v}");
}

#[tokio::test]
async fn recommended_doses_and_totals_read_to_the_dose_steps_precision() {
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 2, "compare": false,
               "dose_step_mg": 2.5, "sample_min": 60}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let mut totals = [0i64; 2];
    for d in v["schedule"].as_array().unwrap() {
        let text = d["dose_mg"].to_string();
        // A multiple of 2.5 mg with at most one decimal, as the JSON text reads.
        assert!(
            text.split('.').nth(1).is_none_or(|f| f == "5" || f == "0"),
            "{text}"
        );
        let halves = (d["dose_mg"].as_f64().unwrap() * 2.0).round() as i64;
        assert_eq!(halves % 5, 0, "{text}");
        totals[d["day"].as_u64().unwrap() as usize - 1] += halves;
    }
    for (i, day) in v["days_summary"].as_array().unwrap().iter().enumerate() {
        assert_eq!(
            (day["total_mg"].as_f64().unwrap() * 2.0).round() as i64,
            totals[i]
        );
        assert!(totals[i] <= 60, "{day}");
    }
}

#[test]
fn the_web_modules_import_each_other_without_circles() {
    // Sibling modules (not the parent `mod.rs`) and which siblings each one names.
    let files: [(&str, &str); 13] = [
        ("assets", include_str!("assets.rs")),
        ("compare", include_str!("compare.rs")),
        ("error", include_str!("error.rs")),
        ("fit", include_str!("fit.rs")),
        ("limits", include_str!("limits.rs")),
        ("next", include_str!("next.rs")),
        ("presets", include_str!("presets.rs")),
        ("recommend", include_str!("recommend.rs")),
        ("render", include_str!("render.rs")),
        ("request", include_str!("request.rs")),
        ("simulate", include_str!("simulate.rs")),
        ("tablets", include_str!("tablets.rs")),
        ("warnings", include_str!("warnings.rs")),
    ];
    let names: Vec<&str> = files.iter().map(|f| f.0).collect();
    let uses = |text: &str, other: &str| {
        // Test modules may reach anywhere; only the code above them counts.
        let code = text.split("#[cfg(test)]").next().unwrap_or(text);
        code.contains(&format!("super::{other}::"))
            || code.contains(&format!("super::{other};"))
            || code.contains(&format!("super::{{{other}"))
    };
    let edges: Vec<(usize, usize)> = (0..files.len())
        .flat_map(|i| (0..files.len()).map(move |j| (i, j)))
        .filter(|&(i, j)| i != j && uses(files[i].1, names[j]))
        .collect();
    assert!(
        edges
            .iter()
            .any(|&(i, j)| names[i] == "recommend" && names[j] == "request")
    );
    // Depth-first search for a cycle.
    fn visit(n: usize, edges: &[(usize, usize)], state: &mut [u8], path: &mut Vec<usize>) -> bool {
        state[n] = 1;
        path.push(n);
        for &(_, m) in edges.iter().filter(|e| e.0 == n) {
            if state[m] == 1 || (state[m] == 0 && visit(m, edges, state, path)) {
                path.push(m);
                return true;
            }
        }
        state[n] = 2;
        path.pop();
        false
    }
    let mut state = vec![0u8; files.len()];
    for n in 0..files.len() {
        let mut path = Vec::new();
        if state[n] == 0 && visit(n, &edges, &mut state, &mut path) {
            let cycle: Vec<&str> = path.iter().map(|&i| names[i]).collect();
            panic!("import circle: {}", cycle.join(" → "));
        }
    }
}

#[tokio::test]
async fn a_numerical_failure_is_422_naming_the_parameter_not_the_solver() {
    let (s, v) = post(
        "/api/simulate",
        json!({"patient": "secondary", "params": {"k0": 1e300, "kappa": 0.9},
               "regimen": "hc20", "days": 1, "sample_min": 60}),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    let e = v["error"].as_str().unwrap();
    assert!(e.contains("`k0` = 1e300"), "{e}");
    for leaked in ["Initial step size", "max_steps", "Bad input"] {
        assert!(!e.contains(leaked), "{e}");
    }
}

#[tokio::test]
async fn recommendations_that_cannot_dose_or_explode_are_refused_or_said() {
    // A per-dose maximum below the dose step: 400 naming the field.
    let v = bad(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 1, "max_dose_mg": 1, "preset": "recommended"}),
        "max_dose_mg",
    )
    .await;
    assert!(
        v["error"].as_str().unwrap().contains("below the dose step"),
        "{v}"
    );
    // A maximum of 0 is legal: feasible false and a warning that no dose can be given.
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 1, "max_dose_mg": 0, "compare": false,
               "preset": "recommended"}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["feasible"], false);
    let warned = v["warnings"].as_array().unwrap();
    assert!(
        warned
            .iter()
            .any(|w| w.as_str().unwrap().contains("NO DOSE CAN BE GIVEN")),
        "{v}"
    );
    // One dosing time: feasibility counts it.
    let (_, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 1, "dose_times": "08:00", "compare": false,
               "preset": "recommended"}),
    )
    .await;
    assert_eq!(v["feasible"], false, "{v}");
    assert!(v["schedule"][0]["qp_status"] == "solved", "{v}");
    // Nc = 1e300: 422 naming the parameter, not 200 with rmse null.
    let (s, v) = post(
        "/api/recommend",
        json!({"patient": "primary", "reference": 10, "days": 1, "params": {"Nc": 1e300}}),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
    assert!(v["error"].as_str().unwrap().contains("Nc = 1e300"), "{v}");
}

#[tokio::test]
async fn a_daily_minimum_is_kept_and_the_guideline_is_a_warning() {
    let body = |min: Option<f64>| {
        let mut b = json!({"patient": "primary", "reference": 4, "days": 2, "compare": false,
                           "preset": "recommended"});
        if let Some(m) = min {
            b["daily_min_mg"] = json!(m);
        }
        b
    };
    let (s, v) = post("/api/recommend", body(None)).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let warned = v["warnings"].to_string();
    assert!(warned.contains("guideline"), "{warned}");
    let (s, v) = post("/api/recommend", body(Some(20.0))).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["settings"]["daily_min_mg"], 20.0);
    for d in v["days_summary"].as_array().unwrap() {
        assert!(d["total_mg"].as_f64().unwrap() >= 20.0, "{d}");
    }
    bad("/api/recommend", body(Some(40.0)), "daily_min_mg").await;
}

#[tokio::test]
async fn kinetics_cbg_and_free_measurements_are_fields_of_the_api() {
    // The -hc presets bind cortisol: free cortisol comes back with the curves, the binding
    // parameters (not w3, kappa) with the parameter table.
    let body = json!({"patient": "primary-hc", "regimen": "hc20", "days": 1, "sample_min": 30,
                      "cbg_nmol_l": 600});
    let (s, v) = post("/api/simulate", body).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let tr = &v["trajectory"];
    let (total, free) = (
        tr["cortisol"].as_array().unwrap(),
        tr["cortisol_free"].as_array().unwrap(),
    );
    assert_eq!(total.len(), free.len());
    for (c, f) in total.iter().zip(free) {
        // C = F·(1 + 3) + 600·F/(55 + F) in nmol/L (docs/facts.md, "Binding"), to 5 digits.
        let (c, f) = (c.as_f64().unwrap() * 27.59, f.as_f64().unwrap() * 27.59);
        let back = 4.0 * f + 600.0 * f / (55.0 + f);
        assert!((back / c - 1.0).abs() < 1e-4, "{c} vs {back}");
    }
    let params: Vec<&str> = v["parameters"]
        .as_array()
        .map(|a| a.iter().filter_map(|p| p["name"].as_str()).collect())
        .unwrap_or_else(|| {
            v["parameters"]
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect()
        });
    assert!(
        params.contains(&"cbg") && !params.contains(&"w3"),
        "{params:?}"
    );
    let (_, lin) = post(
        "/api/simulate",
        json!({"patient": "primary-hc", "kinetics": "linear", "days": 1, "sample_min": 30}),
    )
    .await;
    assert!(lin["trajectory"].get("cortisol_free").is_none(), "{lin}");
    // Bad values name their field.
    bad(
        "/api/simulate",
        json!({"patient": "primary-hc", "kinetics": "bound"}),
        "kinetics",
    )
    .await;
    bad(
        "/api/simulate",
        json!({"patient": "primary", "cbg_nmol_l": 500}),
        "cbg_nmol_l",
    )
    .await;
    bad(
        "/api/simulate",
        json!({"patient": "primary-hc", "cbg_nmol_l": -1}),
        "cbg_nmol_l",
    )
    .await;
    // A salivary value is compared as the total at which it reads; a linear patient has none.
    let saliva = json!([{"day": 1, "clock": "09:00", "cortisol_saliva_nmol_l": 20.0}]);
    let (s, v) = post(
        "/api/simulate",
        json!({"patient": "primary-hc", "regimen": "hc20", "days": 1, "measurements": saliva}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let measured = v["measurements"]["points"][0]["measured_ug_dl"]
        .as_f64()
        .unwrap()
        * 27.59;
    let back = 4.0 * 20.0 + 800.0 * 20.0 / (55.0 + 20.0);
    assert!((measured / back - 1.0).abs() < 1e-9, "{measured} vs {back}");
    let e = bad(
        "/api/simulate",
        json!({"patient": "primary", "days": 1, "measurements": saliva}),
        "measurements[0]",
    )
    .await;
    assert!(e["error"].as_str().unwrap().contains("binding"), "{e}");
}

/// The page's side-by-side comparison: typed regimens at any minute from the current regimen's
/// steady state, each with the clinical measures, and the zone the measures are read against.
#[tokio::test]
async fn compare_answers_each_candidates_clinical_measures_and_the_zone() {
    let (s, v) = post(
        "/api/compare",
        json!({"patient": "primary-hc", "reference": "healthy", "days": 3,
               "start_regimen": "hc20", "sample_min": 5,
               "regimens": ["07:30=10,12:00=5,17:00=5", "08:00=5,16:00=5", "hc20"]}),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let c = v["candidates"].as_array().unwrap();
    assert_eq!(c.len(), 3);
    assert_eq!(c[0]["name"], "07:30=10,12:00=5,17:00=5");
    assert_eq!(c[0]["daily_total_mg"], 20.0);
    assert_eq!(c[1]["daily_total_mg"], 10.0);
    assert_eq!(c[1]["clinical"]["doses_per_day"].as_array().unwrap()[0], 2);
    assert_eq!(c[0]["clinical"]["doses_per_day"].as_array().unwrap()[0], 3);
    // Half the hydrocortisone leaves the patient lower while awake.
    let low = |i: usize| {
        c[i]["clinical"]["min_waking_cortisol_ug_dl"]
            .as_f64()
            .unwrap()
    };
    assert!(low(1) < low(0), "{} vs {}", low(1), low(0));
    let below = |i: usize| c[i]["clinical"]["time_below_zone"].as_f64().unwrap();
    assert!(below(1) > below(0), "{} vs {}", below(1), below(0));
    assert_eq!(
        c[0]["trajectory"]["t_min"].as_array().unwrap().len(),
        3 * 288 + 1
    );
    let z = &v["zone"];
    assert_eq!(z["t_min"].as_array().unwrap().len(), 288);
    assert_eq!(z["waking"], "09:00-20:00");
    // At 10:00 (index 120) the band is Debono's 11.7–20.6 around 15.5, scaled to the goal;
    // at 02:00 (index 24) no lower band holds.
    let (g, lo, hi) = (
        z["goal_ug_dl"][120].as_f64().unwrap(),
        z["lower_ug_dl"][120].as_f64().unwrap(),
        z["upper_ug_dl"][120].as_f64().unwrap(),
    );
    assert!((lo / g - 11.7 / 15.5).abs() < 1e-3 && (hi / g - 20.6 / 15.5).abs() < 1e-3);
    assert_eq!(z["lower_ug_dl"][24], 0.0);
    // A bad candidate is named by its place in the list.
    bad(
        "/api/compare",
        json!({"patient": "primary-hc", "regimens": ["hc20", "07:30=abc"]}),
        "regimens[1]",
    )
    .await;
    bad(
        "/api/compare",
        json!({"patient": "primary-hc",
               "regimens": ["hc20", [{"clock": "07:30", "dose_mg": 10}, {"clock": "7h", "dose_mg": 5}]]}),
        "regimens[1][1].clock",
    )
    .await;
}
