//! The API's one error shape, `{"error": "...", "field": "..."}` with a 4xx status for bad input
//! (5xx only for the server's own trouble), and the JSON body parser that produces it.

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use hpa_core::HpaError;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// An error answered to the client.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub error: String,
    /// The request field at fault (`reference`, `params.k0`, `doses[2].clock`), if any.
    pub field: Option<String>,
}

#[derive(Serialize)]
struct ErrorBody<'a> {
    error: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<&'a str>,
}

impl ApiError {
    /// 400 Bad Request naming `field`.
    pub fn field(field: impl Into<String>, error: impl Into<String>) -> Self {
        ApiError {
            status: StatusCode::BAD_REQUEST,
            error: error.into(),
            field: Some(field.into()),
        }
    }

    /// 422 from a library error caused by the input in `field`.
    pub fn from_hpa(field: impl Into<String>, e: &HpaError) -> Self {
        let (status, field) = match e {
            HpaError::UnknownParameter { key, .. } | HpaError::InvalidParameter { key, .. } => {
                (StatusCode::BAD_REQUEST, format!("params.{key}"))
            }
            HpaError::InvalidInput { .. } => (StatusCode::BAD_REQUEST, field.into()),
            // The input was well-formed but the numerics failed on it (an extreme patient).
            HpaError::Numerical { .. } => (StatusCode::UNPROCESSABLE_ENTITY, field.into()),
        };
        ApiError {
            status,
            error: e.to_string(),
            field: Some(field),
        }
    }

    /// A status without a field (busy, timeout, internal).
    pub fn status(status: StatusCode, error: impl Into<String>) -> Self {
        ApiError {
            status,
            error: error.into(),
            field: None,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = ErrorBody {
            error: &self.error,
            field: self.field.as_deref(),
        };
        (self.status, Json(body)).into_response()
    }
}

/// Parse a JSON request body into `T`, naming the field of any error. A body over the size limit
/// answers 413; anything that is not the expected JSON answers 400.
pub fn parse_json<T: DeserializeOwned>(body: Result<Bytes, BytesRejection>) -> Result<T, ApiError> {
    let bytes = body.map_err(|e| {
        let status = e.status();
        let error = if status == StatusCode::PAYLOAD_TOO_LARGE {
            format!(
                "request body too large: at most {} bytes are accepted",
                super::MAX_BODY_BYTES
            )
        } else {
            format!("cannot read the request body: {e}")
        };
        ApiError::status(status, error)
    })?;
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(ApiError::status(
            StatusCode::BAD_REQUEST,
            "empty request body: expected a JSON object such as {\"patient\": \"primary\"}",
        ));
    }
    let de = &mut serde_json::Deserializer::from_slice(&bytes);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let msg = inner.to_string();
        // serde names an unknown field in its message but not in the path.
        let field = if let Some(rest) = msg.strip_prefix("unknown field `") {
            let name = rest.split('`').next().unwrap_or_default();
            // serde_path_to_error already ends the path with the unknown field's name.
            if path == "." { name.to_string() } else { path }
        } else if let Some(rest) = msg.strip_prefix("missing field `") {
            rest.split('`').next().unwrap_or_default().to_string()
        } else {
            path
        };
        let field = if field == "." || field.is_empty() {
            None
        } else {
            Some(field)
        };
        ApiError {
            status: StatusCode::BAD_REQUEST,
            error: match &field {
                Some(f) => format!("invalid request field `{f}`: {msg}"),
                None => format!("invalid JSON request: {msg}"),
            },
            field,
        }
    })
}
