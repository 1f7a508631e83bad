//! The node sentences of the study's CPs, read straight from `raw-data.json` (shared by the
//! encoder test and bench; the real importer lives elsewhere in the crate).

use cpmem::ml::encoder::sentence_from_items;
use serde_json::Value;

/// The study's CP export, in the folder `CPMEM_STUDY_DATA` names; a missing folder fails
/// the test with the reason, naming the setting.
pub fn raw_data() -> std::path::PathBuf {
    let dir = cpmem::config::study_data_dir();
    cpmem::config::study_file(&dir, cpmem::config::STUDY_CPS).unwrap_or_else(|e| panic!("{e}"))
}

fn items(list: &Value) -> impl Iterator<Item = (&str, &str)> {
    list.as_array()
        .into_iter()
        .flatten()
        .filter_map(|item| Some((item.get("type")?.as_str()?, item.get("content")?.as_str()?)))
}

/// The CPs with at least one situation item (the paper's 209 of 211).
pub fn usable_cps(raw: &Value) -> Vec<&Value> {
    raw.as_array()
        .expect("raw-data.json is a list")
        .iter()
        .filter(|cp| {
            cp["situation"].as_array().is_some_and(|boxes| {
                boxes
                    .iter()
                    .any(|b| b.as_array().is_some_and(|b| !b.is_empty()))
            })
        })
        .collect()
}

/// Every situation and action node sentence of the usable CPs, duplicates included: per CP
/// the flattened situation, then each non-empty human step, then each non-empty robot step.
pub fn node_sentences(raw: &Value) -> Vec<String> {
    let mut out = Vec::new();
    for cp in usable_cps(raw) {
        let boxes = cp["situation"].as_array().into_iter().flatten();
        out.push(sentence_from_items(boxes.flat_map(items)));
        for side in ["HumanAction", "RobotAction"] {
            for step in cp[side].as_array().into_iter().flatten() {
                if step.as_array().is_some_and(|s| !s.is_empty()) {
                    out.push(sentence_from_items(items(step)));
                }
            }
        }
    }
    out
}

pub fn load_raw() -> Value {
    let text = std::fs::read_to_string(raw_data()).expect("raw-data.json reads");
    serde_json::from_str(&text).expect("raw-data.json parses")
}
