//! The study's round outcomes: reading the earlier study's CSV
//! (`data_aggregate_complete.csv`) and the per-condition, per-round table of
//! `GET /v1/study/rounds`.

use std::collections::BTreeMap;

use serde::Serialize;
use utoipa::ToSchema;

use crate::domain::{Episode, EpisodeOutcome};
use crate::store::episodes::ImportedRound;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CsvError {
    #[error("the CSV has no column {0:?}")]
    MissingColumn(&'static str),
    #[error("row {row}, column {column}: {reason}")]
    BadValue {
        row: usize,
        column: &'static str,
        reason: String,
    },
    #[error("not a CSV: {0}")]
    Malformed(String),
}

/// Columns read; `corrected_tick` is the time used in the round.
const PARTICIPANT: &str = "Participant";
const CONDITION: &str = "Condition";
const ROUND: &str = "Roundnr";
const TIME: &str = "corrected_tick";
const ROCKS: &str = "remaining_rocks";
const HARM: &str = "victim_harm";
const SUCCESS: &str = "success";

fn is_na(raw: &str) -> bool {
    raw.is_empty() || raw.eq_ignore_ascii_case("NA")
}

/// Reads the rounds; `NA` (or empty) becomes a missing value. `success` is `win`
/// (true) or any other outcome such as `timeout`/`fatal` (false).
pub fn parse_rounds_csv(bytes: &[u8]) -> Result<Vec<ImportedRound>, CsvError> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let headers = reader
        .headers()
        .map_err(|e| CsvError::Malformed(e.to_string()))?
        .clone();
    let column = |name: &'static str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or(CsvError::MissingColumn(name))
    };
    let cols = [
        column(PARTICIPANT)?,
        column(CONDITION)?,
        column(ROUND)?,
        column(TIME)?,
        column(ROCKS)?,
        column(HARM)?,
        column(SUCCESS)?,
    ];
    let mut rounds = Vec::new();
    for (i, record) in reader.records().enumerate() {
        // Row numbers as a spreadsheet shows them: the header is row 1.
        let row = i + 2;
        let record = record.map_err(|e| CsvError::Malformed(format!("row {row}: {e}")))?;
        let get = |k: usize| record.get(cols[k]).unwrap_or("");
        let text = |k: usize, column: &'static str| -> Result<String, CsvError> {
            let v = get(k);
            if is_na(v) {
                return Err(CsvError::BadValue {
                    row,
                    column,
                    reason: "must not be missing".into(),
                });
            }
            Ok(v.to_owned())
        };
        let number = |k: usize, column: &'static str| -> Result<Option<u32>, CsvError> {
            let v = get(k);
            if is_na(v) {
                return Ok(None);
            }
            // Some exports write integers as `3000.0`.
            v.parse::<f64>()
                .ok()
                .filter(|f| {
                    f.fract() == 0.0
                        && *f >= 0.0
                        && *f <= f64::from(crate::domain::MAX_OUTCOME_VALUE)
                })
                .map(|f| Some(f as u32))
                .ok_or_else(|| CsvError::BadValue {
                    row,
                    column,
                    reason: format!("not a count: {v:?}"),
                })
        };
        let round = number(2, ROUND)?.ok_or_else(|| CsvError::BadValue {
            row,
            column: ROUND,
            reason: "must not be missing".into(),
        })?;
        if round == 0 {
            return Err(CsvError::BadValue {
                row,
                column: ROUND,
                reason: "rounds count from 1".into(),
            });
        }
        let success = match get(6) {
            v if is_na(v) => None,
            v => Some(v.eq_ignore_ascii_case("win")),
        };
        rounds.push(ImportedRound {
            participant: text(0, PARTICIPANT)?,
            condition: text(1, CONDITION)?,
            round,
            outcome: EpisodeOutcome {
                time_elapsed: number(3, TIME)?,
                remaining_rocks: number(4, ROCKS)?,
                victim_harm: number(5, HARM)?,
                success,
            },
        });
    }
    Ok(rounds)
}

/// Mean and sample standard deviation (n − 1, as a spreadsheet's STDEV) of the
/// values present; `missing` counts the `NA`s left out.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Summary {
    pub n: usize,
    pub missing: usize,
    pub mean: Option<f64>,
    pub std: Option<f64>,
}

impl Summary {
    fn of(values: &[Option<f64>]) -> Self {
        let present: Vec<f64> = values.iter().flatten().copied().collect();
        let n = present.len();
        let mean = (n > 0).then(|| present.iter().sum::<f64>() / n as f64);
        let std = mean.filter(|_| n > 1).map(|m| {
            (present.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        });
        Self {
            n,
            missing: values.len() - n,
            mean,
            std,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct RoundRow {
    pub condition: String,
    pub round: u32,
    /// Episodes with an outcome in this condition and round.
    pub n: usize,
    /// Wins over the episodes whose success is known; `null` when none is.
    pub success_rate: Option<f64>,
    /// Episodes whose success is missing (`NA`), left out of the rate.
    pub success_missing: usize,
    pub time_elapsed: Summary,
    pub remaining_rocks: Summary,
    pub victim_harm: Summary,
}

/// The paper's per-round comparison table, ordered by condition, then round.
pub fn round_table(episodes: &[Episode]) -> Vec<RoundRow> {
    let mut groups: BTreeMap<(String, u32), Vec<EpisodeOutcome>> = BTreeMap::new();
    for episode in episodes {
        if let (Some(condition), Some(outcome)) = (&episode.condition, episode.outcome) {
            groups
                .entry((condition.clone(), episode.round))
                .or_default()
                .push(outcome);
        }
    }
    groups
        .into_iter()
        .map(|((condition, round), outcomes)| {
            let field = |f: fn(&EpisodeOutcome) -> Option<u32>| -> Vec<Option<f64>> {
                outcomes.iter().map(|o| f(o).map(f64::from)).collect()
            };
            let known: Vec<bool> = outcomes.iter().filter_map(|o| o.success).collect();
            let wins = known.iter().filter(|&&w| w).count();
            RoundRow {
                condition,
                round,
                n: outcomes.len(),
                success_rate: (!known.is_empty()).then(|| wins as f64 / known.len() as f64),
                success_missing: outcomes.len() - known.len(),
                time_elapsed: Summary::of(&field(|o| o.time_elapsed)),
                remaining_rocks: Summary::of(&field(|o| o.remaining_rocks)),
                victim_harm: Summary::of(&field(|o| o.victim_harm)),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn na_is_missing_and_columns_are_named() {
        let csv = "\"\",\"Participant\",\"Condition\",\"Roundnr\",\"corrected_tick\",\"remaining_rocks\",\"victim_harm\",\"success\"\n\
                   \"1\",4005,\"C3\",1,NA,0,400,\"win\"\n\"2\",4005,\"C3\",2,3000,16,NA,\"timeout\"\n";
        let rounds = parse_rounds_csv(csv.as_bytes()).unwrap();
        assert_eq!(rounds[0].outcome.time_elapsed, None);
        assert_eq!(rounds[0].outcome.success, Some(true));
        assert_eq!(rounds[1].outcome.success, Some(false));
        assert_eq!(rounds[1].outcome.victim_harm, None);
        assert_eq!(
            parse_rounds_csv(b"Participant,Condition\n1,C1\n").unwrap_err(),
            CsvError::MissingColumn("Roundnr")
        );
        let bad = "Participant,Condition,Roundnr,corrected_tick,remaining_rocks,victim_harm,success\n1,C1,1,lots,0,0,win\n";
        assert!(matches!(
            parse_rounds_csv(bad.as_bytes()).unwrap_err(),
            CsvError::BadValue {
                row: 2,
                column: "corrected_tick",
                ..
            }
        ));
    }

    #[test]
    fn summary_uses_the_sample_deviation() {
        let s = Summary::of(&[Some(1.0), Some(3.0), None]);
        assert_eq!((s.n, s.missing, s.mean), (2, 1, Some(2.0)));
        assert!((s.std.unwrap() - 2f64.sqrt()).abs() < 1e-12);
    }
}
