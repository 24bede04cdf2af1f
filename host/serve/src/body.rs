//! Request bodies read as JSON with errors that name the field, and the
//! error every handler answers with.

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, Request};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde::de::DeserializeOwned;
use utoipa::ToSchema;

/// An error answer: what was wrong and, for a bad request, which field.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ErrorBody {
    /// What was wrong.
    pub error: String,
    /// The request field it is about (`seed`, `plan[2]`), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// An error with its status.
#[derive(Debug, Clone)]
pub struct ApiError {
    pub status: StatusCode,
    pub body: ErrorBody,
}

impl ApiError {
    pub fn new(status: StatusCode, error: impl Into<String>) -> ApiError {
        ApiError {
            status,
            body: ErrorBody {
                error: error.into(),
                field: None,
            },
        }
    }

    /// 422: `field` of the request is wrong.
    pub fn invalid(field: &str, error: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, error).field(field)
    }

    /// 422 unless `text`, the `{id}` of a path, reads as an id of type `T`
    /// (a live run's `u64`, a run log's `i64`).
    pub fn path_id<T: std::str::FromStr>(text: &str) -> Result<T, ApiError> {
        text.parse()
            .map_err(|_| ApiError::invalid("id", format!("id: {text:?} is not a run id")))
    }

    pub fn not_found(error: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, error)
    }

    pub fn internal(error: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, error)
    }

    #[must_use]
    pub fn field(mut self, field: &str) -> ApiError {
        self.body.field = Some(field.to_owned());
        self
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(self.body)).into_response()
    }
}

/// A JSON body of type `T`; a body that is too large is refused with 413,
/// one that does not read as `T` with 400 (malformed JSON) or 422 (a field
/// of the wrong type, missing or unknown), naming the field.
#[derive(Debug)]
pub struct Body<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for Body<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let bytes = Bytes::from_request(req, state).await.map_err(too_large)?;
        parse(&bytes).map(Body)
    }
}

fn too_large(r: BytesRejection) -> ApiError {
    let status = r.status();
    if status == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::new(status, "the request body is larger than this server takes")
    } else {
        ApiError::new(status, format!("the request body could not be read: {r}"))
    }
}

/// `bytes` as `T`, or the error naming the field.
pub fn parse<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let message = inner.to_string();
        if inner.is_syntax() || inner.is_eof() {
            return ApiError::new(
                StatusCode::BAD_REQUEST,
                format!("the body is not JSON: {message}"),
            );
        }
        let field = if path == "." {
            backticked(&message).unwrap_or_else(|| "body".to_owned())
        } else {
            path
        };
        ApiError::invalid(&field, format!("{field}: {message}"))
    })?;
    de.end().map_err(|e| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("the body has more after its JSON value: {e}"),
        )
    })?;
    Ok(value)
}

/// The first name in backticks of a serde message (`missing field `task``).
fn backticked(message: &str) -> Option<String> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    Some(message[start..start + len].to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code, reason = "only read to check the errors")]
    struct Req {
        task: String,
        seed: Option<u64>,
        steps: Option<Vec<u32>>,
    }

    fn error_of(text: &str) -> ApiError {
        parse::<Req>(text.as_bytes()).expect_err("refused")
    }

    #[test]
    fn errors_name_the_field() {
        let e = error_of(r#"{"task": "t", "seed": "three"}"#);
        assert_eq!(e.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(e.body.field.as_deref(), Some("seed"));
        assert!(
            e.body.error.starts_with("seed: invalid type: string"),
            "{}",
            e.body.error
        );

        let e = error_of(r#"{"task": "t", "steps": [1, "x"]}"#);
        assert_eq!(e.body.field.as_deref(), Some("steps[1]"));

        let e = error_of(r#"{"seed": 3}"#);
        assert_eq!(e.body.field.as_deref(), Some("task"));
        assert!(
            e.body.error.starts_with("task: missing field `task`"),
            "{}",
            e.body.error
        );

        let e = error_of(r#"{"task": "t", "sed": 3}"#);
        assert_eq!(e.body.field.as_deref(), Some("sed"));

        let e = error_of(r#"{"task": "#);
        assert_eq!(e.status, StatusCode::BAD_REQUEST);
        assert_eq!(e.body.field, None);

        assert!(parse::<Req>(br#"{"task": "t"}"#).is_ok());
    }
}
