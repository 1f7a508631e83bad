//! The study's per-round comparison table and the import of the earlier study's rounds.

use axum::Json;
use axum::extract::{Extension, Request, State};
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::body_bytes;
use super::state::AppState;
use crate::auth::Principal;
use crate::domain::ValidationError;
use crate::outcomes::{CsvError, RoundRow, parse_rounds_csv, round_table};

#[derive(Debug, Serialize, ToSchema)]
pub struct StudyRounds {
    pub rounds: Vec<RoundRow>,
}

/// Per condition and round: n, success rate, and mean/std of time elapsed,
/// remaining rocks and victim harm over the episodes with an outcome.
#[utoipa::path(get, path = "/v1/study/rounds", tag = "study",
    responses((status = 200, description = "The table, by condition then round", body = StudyRounds)),
    security(("api_key" = ["operator"])))]
pub async fn study_rounds(State(state): State<AppState>) -> ApiResult<Json<StudyRounds>> {
    let episodes = state.store.finished_episodes().await?;
    Ok(Json(StudyRounds {
        rounds: round_table(&episodes),
    }))
}

#[derive(Debug, Serialize, ToSchema)]
pub struct OutcomeImport {
    /// Rows read from the CSV.
    pub read: usize,
    pub created: usize,
    /// Rounds already imported before.
    pub already_present: usize,
    /// `NA` values among the imported columns (stored as missing).
    pub missing_values: usize,
}

impl From<CsvError> for ApiError {
    fn from(e: CsvError) -> Self {
        match &e {
            CsvError::MissingColumn(column) => {
                ApiError::Invalid(ValidationError::new(*column, e.to_string()))
            }
            CsvError::BadValue { column, .. } => {
                ApiError::Invalid(ValidationError::new(*column, e.to_string()))
            }
            CsvError::Malformed(m) => ApiError::MalformedBody(m.clone()),
        }
    }
}

/// Reads the CSV and stores its rounds (safe to repeat); shared by the CLI.
pub async fn import_outcomes_bytes(
    store: &dyn crate::store::Store,
    bytes: &[u8],
    actor: &crate::domain::Actor,
) -> Result<OutcomeImport, ApiError> {
    let rounds = parse_rounds_csv(bytes)?;
    let read = rounds.len();
    let missing_values = rounds
        .iter()
        .map(|r| {
            let o = r.outcome;
            [
                o.time_elapsed.is_none(),
                o.remaining_rocks.is_none(),
                o.victim_harm.is_none(),
                o.success.is_none(),
            ]
            .iter()
            .filter(|&&m| m)
            .count()
        })
        .sum();
    let report = store.import_rounds(rounds, actor).await?;
    Ok(OutcomeImport {
        read,
        created: report.created,
        already_present: report.already_present,
        missing_values,
    })
}

/// Import the earlier study's round outcomes (`data_aggregate_complete.csv`) as
/// episodes of conditions C1/C2/C3. Idempotent; all rows or none.
#[utoipa::path(post, path = "/v1/import-outcomes", tag = "study",
    request_body(content = String, content_type = "text/csv"),
    responses(
        (status = 200, description = "Imported", body = OutcomeImport),
        (status = 400, description = "Not a CSV", body = ErrorBody),
        (status = 415, description = "Not text/csv", body = ErrorBody),
        (status = 422, description = "A column is missing or a value is bad; `field` names the column", body = ErrorBody),
    ),
    security(("api_key" = ["admin"])))]
pub async fn import_outcomes(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    req: Request,
) -> ApiResult<Json<OutcomeImport>> {
    let is_csv = req
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|m| m.trim().eq_ignore_ascii_case("text/csv"));
    if !is_csv {
        return Err(ApiError::MediaTypeExpected("text/csv"));
    }
    let bytes = body_bytes(req, &state).await?;
    Ok(Json(
        import_outcomes_bytes(state.store.as_ref(), &bytes, &principal.actor()).await?,
    ))
}
