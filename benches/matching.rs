//! In-process tick-match latency: `Snapshot::query` over the study's 209 CPs and over
//! 100,000 generated CPs, for realistic MATRX fact sets.
//!
//! `cargo bench --bench matching` (release). Prints p50/p99/p99.9 per fact set size.

use std::collections::HashSet;
use std::sync::Arc;
use std::time::{Duration, Instant};

use cpmem::domain::{Condition, Pattern, PatternContent, Status, Text};
use cpmem::matching::{Memory, NormFact, Scope, Snapshot};
use rand::rngs::StdRng;
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};

const STUDY_FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/co-learning/raw-data.json"
);
const QUERIES: usize = 20_000;

fn pattern(content: PatternContent) -> Arc<Pattern> {
    let now = chrono::Utc::now();
    Arc::new(Pattern {
        id: uuid::Uuid::new_v4(),
        status: Status::Active,
        status_reason: None,
        version: 1,
        created_at: now,
        updated_at: now,
        episode_id: None,
        content,
    })
}

fn text(s: &str) -> Option<Text> {
    Some(Text::parse(s, "bench").expect("valid text"))
}

struct Vocab {
    objects: Vec<String>,
    locations: Vec<String>,
    actors: Vec<String>,
}

fn vocab(study: &[PatternContent]) -> Vocab {
    let mut v = Vocab {
        objects: vec![],
        locations: vec![],
        actors: vec![],
    };
    for c in study.iter().flat_map(|p| &p.situation) {
        for (slot, list) in [
            (&c.object, &mut v.objects),
            (&c.location, &mut v.locations),
            (&c.actor, &mut v.actors),
        ] {
            if let Some(t) = slot
                && !list.iter().any(|known| known == t.as_str())
            {
                list.push(t.as_str().to_owned());
            }
        }
    }
    v
}

/// 100,000 CPs like the study's (copies of its situations with fresh ids), a third of
/// them in new places (`Sector N`), as a grown memory would have.
fn generated(study: &[PatternContent], n: usize, rng: &mut StdRng) -> Vec<Arc<Pattern>> {
    (0..n)
        .map(|i| {
            let mut content = study.choose(rng).expect("study CPs").clone();
            content.cp_num = None;
            if i % 3 == 0 {
                let sector = format!("Sector {}", rng.random_range(0..500));
                for c in &mut content.situation {
                    if c.location.is_some() {
                        c.location = text(&sector);
                    }
                }
            }
            pattern(content)
        })
        .collect()
}

/// A tick's facts: every rock with the areas it is in, the human and the victim.
fn facts(v: &Vocab, n: usize, rng: &mut StdRng) -> Vec<NormFact> {
    let norm = |s: &str| cpmem::domain::normalize(s);
    (0..n)
        .map(|i| {
            if i == 0 {
                NormFact {
                    object: None,
                    locations: Some(vec![norm(v.locations.choose(rng).unwrap())]),
                    actor: Some(norm("Human")),
                }
            } else {
                let locations = (0..rng.random_range(1..=3))
                    .map(|_| norm(v.locations.choose(rng).unwrap()))
                    .collect();
                NormFact {
                    object: Some(norm(v.objects.choose(rng).unwrap())),
                    locations: Some(locations),
                    actor: None,
                }
            }
        })
        .collect()
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn measure(label: &str, snapshot: &Snapshot, v: &Vocab, n_facts: usize) {
    let mut rng = StdRng::seed_from_u64(n_facts as u64);
    let sets: Vec<Vec<NormFact>> = (0..256).map(|_| facts(v, n_facts, &mut rng)).collect();
    let preferred = HashSet::new();
    let mut times = Vec::with_capacity(QUERIES);
    let mut hits = 0usize;
    for i in 0..QUERIES {
        let started = Instant::now();
        let memory = Memory {
            preload: &preferred,
            participant: None,
        };
        let found = snapshot.query(&sets[i % sets.len()], &memory, Scope::All, false, 20);
        times.push(started.elapsed());
        hits += found.hits.len();
    }
    times.sort();
    println!(
        "{label:>12} CPs={:>6} facts={n_facts:>2}: p50 {:>9.1?} p99 {:>9.1?} p99.9 {:>9.1?}  (mean {:.1} CPs hold)",
        snapshot.len(),
        percentile(&times, 0.5),
        percentile(&times, 0.99),
        percentile(&times, 0.999),
        hits as f64 / QUERIES as f64
    );
}

fn main() -> anyhow::Result<()> {
    let bytes = std::fs::read(STUDY_FILE)?;
    let study = cpmem::importer::parse_study(&bytes)?.patterns;
    assert_eq!(study.len(), 209);
    let v = vocab(&study);
    let _ = Condition::default();

    let patterns: Vec<Arc<Pattern>> = study.iter().cloned().map(pattern).collect();
    let started = Instant::now();
    let small = Snapshot::build(1, &patterns);
    println!("index build: 209 CPs in {:.1?}", started.elapsed());
    for n in [4, 12, 24] {
        measure("study", &small, &v, n);
    }

    let mut rng = StdRng::seed_from_u64(7);
    let many = generated(&study, 100_000, &mut rng);
    let started = Instant::now();
    let large = Snapshot::build(1, &many);
    println!("index build: 100,000 CPs in {:.1?}", started.elapsed());
    for n in [4, 12, 24] {
        measure("generated", &large, &v, n);
    }
    Ok(())
}
