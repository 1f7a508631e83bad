//! Reads the study's CP file (`raw-data.json`) into the store.

use serde::Serialize;
use utoipa::ToSchema;

use crate::domain::{Actor, PatternContent, StudyPattern, from_json_value};
use crate::store::{Store, StoreError};

/// CPs go to the store in batches so progress can be shown between them.
const BATCH: usize = 25;

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("not JSON: {0}")]
    NotJson(String),
    #[error("expected a JSON list of CPs")]
    NotAList,
}

/// An element of the file that was not imported, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, ToSchema)]
pub struct Skipped {
    /// Position in the file, from 0.
    pub index: usize,
    pub cp_num: Option<u64>,
    pub field: String,
    pub reason: String,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, ToSchema)]
pub struct ImportSummary {
    /// CPs read from the file that are valid.
    pub read: usize,
    pub created: usize,
    /// Valid CPs whose `cp_num` was already stored (a re-import).
    pub already_present: usize,
    pub skipped: Vec<Skipped>,
}

pub struct Parsed {
    pub patterns: Vec<PatternContent>,
    pub skipped: Vec<Skipped>,
}

pub fn parse_study(bytes: &[u8]) -> Result<Parsed, ImportError> {
    let value: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|e| ImportError::NotJson(e.to_string()))?;
    let serde_json::Value::Array(elements) = value else {
        return Err(ImportError::NotAList);
    };
    let mut patterns = Vec::with_capacity(elements.len());
    let mut skipped = Vec::new();
    for (index, element) in elements.into_iter().enumerate() {
        let cp_num = element.get("cp_num").and_then(serde_json::Value::as_u64);
        match from_json_value::<StudyPattern>(element).and_then(StudyPattern::into_content) {
            Ok(content) => patterns.push(content),
            Err(e) => skipped.push(Skipped {
                index,
                cp_num,
                field: e.field,
                reason: e.reason,
            }),
        }
    }
    Ok(Parsed { patterns, skipped })
}

/// Stores parsed CPs; `progress` is told how many were handled so far.
pub async fn store_parsed(
    store: &dyn Store,
    parsed: Parsed,
    actor: &Actor,
    mut progress: impl FnMut(usize),
) -> Result<ImportSummary, StoreError> {
    let mut summary = ImportSummary {
        read: parsed.patterns.len(),
        skipped: parsed.skipped,
        ..Default::default()
    };
    let mut done = 0;
    let mut patterns = parsed.patterns.into_iter().peekable();
    while patterns.peek().is_some() {
        let batch: Vec<PatternContent> = patterns.by_ref().take(BATCH).collect();
        done += batch.len();
        let report = store.import_patterns(batch, actor).await?;
        summary.created += report.created;
        summary.already_present += report.already_present;
        progress(done);
    }
    Ok(summary)
}
