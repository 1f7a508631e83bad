//! From graph embeddings to the CP to preload: K-means per run, the paper's cluster tables,
//! the paper's selection rule for one run, and the consensus rule over several runs.
//!
//! Tie-breaks (so equal inputs always give the same pick): among clusters with the same
//! success rate the larger wins, then the one holding the earliest CP (input order); among
//! CPs equally near a centroid, or with equal mean co-association, the earliest CP wins. The
//! input order is the store's (oldest first, i.e. `cp_num` order for the study import).

use linfa::DatasetBase;
use linfa::traits::{Fit, Predict};
use linfa_clustering::KMeans;
use ndarray::Array2;
use rand_xoshiro::Xoshiro256Plus;
use rand_xoshiro::rand_core::SeedableRng;
use serde::Serialize;

use crate::ml::graph::{LABELLED_RELATIONS, relation_name};

/// What the tables need to know about one CP.
#[derive(Debug, Clone, PartialEq)]
pub struct CpFacts {
    pub success: bool,
    pub time_elapsed: f64,
    pub remaining_rocks: f64,
    pub victim_harm: f64,
    /// Labelled action edges by relation id (index 0, `has_situation`, unused).
    pub action_edges: [usize; LABELLED_RELATIONS],
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EdgeLabelShare {
    pub label: String,
    pub count: usize,
    /// Of the cluster's action edges.
    pub percent: f64,
}

/// One row of the paper's two cluster tables.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClusterSummary {
    pub cluster: usize,
    pub size: usize,
    pub success_rate: f64,
    pub mean_time_elapsed: f64,
    pub mean_remaining_rocks: f64,
    pub mean_victim_harm: f64,
    pub edge_labels: Vec<EdgeLabelShare>,
    /// Indices of the member CPs (input order).
    pub members: Vec<usize>,
}

/// K-means (linfa, k-means++ init, 10 restarts, seeded) on the embeddings: labels and
/// centroids. `k` is clamped to the number of points.
pub fn kmeans(points: &[Vec<f32>], k: usize, seed: u64) -> (Vec<usize>, Vec<Vec<f64>>) {
    let n = points.len();
    let dim = points.first().map_or(0, Vec::len);
    let k = k.clamp(1, n.max(1));
    let data = Array2::from_shape_fn((n, dim), |(i, j)| f64::from(points[i][j]));
    let dataset = DatasetBase::from(data.clone());
    let model = KMeans::params_with_rng(k, Xoshiro256Plus::seed_from_u64(seed))
        .max_n_iterations(300)
        .tolerance(1e-8)
        .fit(&dataset)
        .expect("k-means on finite points with 1 <= k <= n");
    let labels = model.predict(&data).to_vec();
    let centroids = model
        .centroids()
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect();
    (labels, centroids)
}

/// The cluster tables, one row per cluster id `0..k` (empty clusters included, size 0).
pub fn summarize(labels: &[usize], k: usize, facts: &[CpFacts]) -> Vec<ClusterSummary> {
    (0..k)
        .map(|c| {
            let members: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == c).collect();
            let size = members.len();
            let mean = |f: &dyn Fn(&CpFacts) -> f64| {
                if size == 0 {
                    0.0
                } else {
                    members.iter().map(|&i| f(&facts[i])).sum::<f64>() / size as f64
                }
            };
            let mut counts = [0usize; LABELLED_RELATIONS];
            for &i in &members {
                for (c, v) in counts.iter_mut().zip(facts[i].action_edges) {
                    *c += v;
                }
            }
            let total: usize = counts.iter().sum();
            let edge_labels = (1..LABELLED_RELATIONS)
                .map(|r| EdgeLabelShare {
                    label: relation_name(r),
                    count: counts[r],
                    percent: if total == 0 {
                        0.0
                    } else {
                        100.0 * counts[r] as f64 / total as f64
                    },
                })
                .collect();
            ClusterSummary {
                cluster: c,
                size,
                success_rate: mean(&|f| f64::from(u8::from(f.success))),
                mean_time_elapsed: mean(&|f| f.time_elapsed),
                mean_remaining_rocks: mean(&|f| f.remaining_rocks),
                mean_victim_harm: mean(&|f| f.victim_harm),
                edge_labels,
                members,
            }
        })
        .collect()
}

/// The cluster with the highest success rate (ties: larger, then earliest member).
pub fn best_cluster(table: &[ClusterSummary]) -> Option<&ClusterSummary> {
    table.iter().filter(|c| c.size > 0).min_by(|a, b| {
        b.success_rate
            .total_cmp(&a.success_rate)
            .then(b.size.cmp(&a.size))
            .then(a.members[0].cmp(&b.members[0]))
    })
}

/// The paper's rule for one run: in the best cluster, the CP nearest its centroid
/// (Euclidean; ties: earliest CP). Returns (CP index, cluster id).
pub fn paper_pick(
    points: &[Vec<f32>],
    table: &[ClusterSummary],
    centroids: &[Vec<f64>],
) -> Option<(usize, usize)> {
    let best = best_cluster(table)?;
    let centroid = &centroids[best.cluster];
    let dist = |i: usize| -> f64 {
        points[i]
            .iter()
            .zip(centroid)
            .map(|(a, b)| (f64::from(*a) - b).powi(2))
            .sum()
    };
    let pick = best
        .members
        .iter()
        .copied()
        .min_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)))?;
    Some((pick, best.cluster))
}

/// `C[i][j]` = share of runs in which CPs i and j were in one cluster (row-major n × n).
pub fn co_association(runs: &[Vec<usize>]) -> Vec<f64> {
    let n = runs.first().map_or(0, Vec::len);
    let mut c = vec![0.0; n * n];
    for labels in runs {
        for i in 0..n {
            for j in 0..n {
                if labels[i] == labels[j] {
                    c[i * n + j] += 1.0;
                }
            }
        }
    }
    let r = runs.len().max(1) as f64;
    c.iter_mut().for_each(|v| *v /= r);
    c
}

/// Average-linkage agglomerative clustering on the distance `1 − C` down to `k` clusters
/// (evidence accumulation, Fred & Jain). Written here rather than taken from a crate so the
/// merge order, ties included, is fully determined: the closest pair merges, ties going to
/// the pair with the smallest (earliest member, earliest member). Labels are numbered by
/// each cluster's earliest member. O(n³), fine for hundreds of CPs.
pub fn cluster_co_association(c: &[f64], n: usize, k: usize) -> Vec<usize> {
    let k = k.clamp(1, n.max(1));
    // Each cluster: members (sorted) and average similarity to every other via sums.
    let mut clusters: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
    // sim[a][b] = sum of C over members of a × members of b.
    let mut sum: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| c[i * n + j]).collect())
        .collect();
    let mut alive: Vec<bool> = vec![true; n];
    let mut count = n;
    while count > k {
        let mut best: Option<(f64, usize, usize)> = None;
        for a in 0..n {
            if !alive[a] {
                continue;
            }
            for b in a + 1..n {
                if !alive[b] {
                    continue;
                }
                let avg = sum[a][b] / (clusters[a].len() * clusters[b].len()) as f64;
                let better = match best {
                    None => true,
                    // Higher similarity first; ties keep the earlier pair (scan order is by
                    // earliest member because cluster a keeps its slot after merging).
                    Some((s, _, _)) => avg > s + 1e-12,
                };
                if better {
                    best = Some((avg, a, b));
                }
            }
        }
        let Some((_, a, b)) = best else { break };
        let moved = std::mem::take(&mut clusters[b]);
        clusters[a].extend(moved);
        clusters[a].sort_unstable();
        alive[b] = false;
        for x in 0..n {
            if alive[x] && x != a {
                let s = sum[a][x] + sum[b][x];
                sum[a][x] = s;
                sum[x][a] = s;
            }
        }
        count -= 1;
    }
    let mut labels = vec![0; n];
    let mut order: Vec<usize> = (0..n).filter(|&a| alive[a]).collect();
    order.sort_by_key(|&a| clusters[a][0]);
    for (label, &a) in order.iter().enumerate() {
        for &i in &clusters[a] {
            labels[i] = label;
        }
    }
    labels
}

/// The consensus rule: cluster the co-association matrix into `k` clusters, take the one with
/// the highest success rate, and its medoid (highest mean co-association with the other
/// members; ties: earliest CP). Returns (labels, table, CP index, cluster id).
pub fn consensus_pick(
    runs: &[Vec<usize>],
    k: usize,
    facts: &[CpFacts],
) -> Option<(Vec<usize>, Vec<ClusterSummary>, usize, usize)> {
    let n = facts.len();
    let c = co_association(runs);
    let labels = cluster_co_association(&c, n, k);
    let k = labels.iter().max().map_or(0, |m| m + 1);
    let table = summarize(&labels, k, facts);
    let best = best_cluster(&table)?;
    let score = |i: usize| -> f64 {
        let others = best.members.len().saturating_sub(1).max(1) as f64;
        best.members
            .iter()
            .filter(|&&j| j != i)
            .map(|&j| c[i * n + j])
            .sum::<f64>()
            / others
    };
    let pick = best
        .members
        .iter()
        .copied()
        .min_by(|&a, &b| score(b).total_cmp(&score(a)).then(a.cmp(&b)))?;
    let cluster = best.cluster;
    Some((labels, table, pick, cluster))
}

/// A 2-d t-SNE of the embeddings (bhtsne, exact gradient), for pictures only: it is not
/// stable enough to cluster on. Seeded through its initial layout.
pub fn tsne(points: &[Vec<f32>], seed: u64) -> Vec<[f32; 2]> {
    let n = points.len();
    if n < 5 {
        return points
            .iter()
            .map(|p| {
                [
                    p.first().copied().unwrap_or(0.0),
                    p.get(1).copied().unwrap_or(0.0),
                ]
            })
            .collect();
    }
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let init: Vec<f32> = (0..2 * n)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 1e-2
        })
        .collect();
    let rows: Vec<&[f32]> = points.iter().map(Vec::as_slice).collect();
    let perplexity = (((n - 1) / 3) as f32).min(30.0);
    let mut t: bhtsne::tSNE<f32, &[f32]> = bhtsne::tSNE::new(&rows);
    t.perplexity(perplexity)
        .epochs(1000)
        .initial_embedding(init)
        .exact(|a, b| {
            a.iter()
                .zip(b.iter())
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f32>()
                .sqrt()
        });
    t.embedding().chunks(2).map(|c| [c[0], c[1]]).collect()
}
