//! The API tests' requests: the router answered in-process with `tower::ServiceExt::oneshot`.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use serde_json::Value;
use tower::ServiceExt;

use super::router;

/// `method uri` with an optional JSON body: the status, the body (JSON, or text as a JSON
/// string) and the content type.
pub async fn call(method: &str, uri: &str, body: Option<String>) -> (StatusCode, Value, String) {
    let req = Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", "application/json")
        .body(body.map_or_else(Body::empty, Body::from))
        .unwrap();
    let resp = router().oneshot(req).await.unwrap();
    let status = resp.status();
    let ctype = resp
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    let v = if ctype.starts_with("application/json") {
        serde_json::from_slice(&bytes).unwrap()
    } else {
        Value::String(String::from_utf8_lossy(&bytes).into_owned())
    };
    (status, v, ctype)
}

/// POST a JSON body: the status and the answer.
pub async fn post(uri: &str, body: Value) -> (StatusCode, Value) {
    let (s, v, _) = call("POST", uri, Some(body.to_string())).await;
    (s, v)
}

/// A 400 naming `field`, its message containing `words`.
pub async fn refused(uri: &str, body: Value, field: &str, words: &str) {
    let (s, v) = post(uri, body.clone()).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{body} -> {v}");
    assert_eq!(v["field"], field, "{body} -> {v}");
    let e = v["error"].as_str().unwrap();
    assert!(e.contains(words), "{body} -> {e}");
}
