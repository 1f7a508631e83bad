//! The RGCN's parameters as flat row-major arrays, initialised the way PyTorch Geometric
//! initialises this recipe (so runs are comparable with the reference), from a seed.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::ml::graph::{CP_FEATURES, NODE_CLASSES, RELATIONS};

/// Width of both RGCN layers.
pub const HIDDEN: usize = 8;
/// Weight slabs per layer: the 19 relations and the root weight (stored last).
pub const SLABS: usize = RELATIONS + 1;
pub const ROOT: usize = RELATIONS;

#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub dim: usize,
    /// `W_up`: `[6][dim]`, no bias (cp features → text width).
    pub w_up: Vec<f32>,
    /// Layer 1: `[20][dim][8]`, relation r at slab r, root weight at slab 19.
    pub w1: Vec<f32>,
    pub b1: Vec<f32>,
    /// Layer 2: `[20][8][8]`, same slab order.
    pub w2: Vec<f32>,
    pub b2: Vec<f32>,
    /// Classifier `[8][10]` and its bias.
    pub w3: Vec<f32>,
    pub b3: Vec<f32>,
}

/// 6D + (19·8D + 8D + 8) + (19·64 + 64 + 8) + 90.
pub fn parameter_count(dim: usize) -> usize {
    CP_FEATURES * dim
        + SLABS * dim * HIDDEN
        + HIDDEN
        + SLABS * HIDDEN * HIDDEN
        + HIDDEN
        + HIDDEN * NODE_CLASSES
        + NODE_CLASSES
}

fn uniform(rng: &mut StdRng, n: usize, bound: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

impl Params {
    /// `W_up` and the classifier as `torch.nn.Linear` (U(±1/√fan_in)), the RGCN weights and
    /// root weights Glorot-uniform, RGCN biases zero (PyG's `RGCNConv`).
    pub fn init(dim: usize, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let w_up = uniform(
            &mut rng,
            CP_FEATURES * dim,
            1.0 / (CP_FEATURES as f32).sqrt(),
        );
        let w1 = uniform(
            &mut rng,
            SLABS * dim * HIDDEN,
            (6.0 / (dim + HIDDEN) as f32).sqrt(),
        );
        let w2 = uniform(
            &mut rng,
            SLABS * HIDDEN * HIDDEN,
            (6.0 / (2 * HIDDEN) as f32).sqrt(),
        );
        let bound3 = 1.0 / (HIDDEN as f32).sqrt();
        let w3 = uniform(&mut rng, HIDDEN * NODE_CLASSES, bound3);
        let b3 = uniform(&mut rng, NODE_CLASSES, bound3);
        Self {
            dim,
            w_up,
            w1,
            b1: vec![0.0; HIDDEN],
            w2,
            b2: vec![0.0; HIDDEN],
            w3,
            b3,
        }
    }

    pub fn zeros_like(&self) -> Self {
        Self {
            dim: self.dim,
            w_up: vec![0.0; self.w_up.len()],
            w1: vec![0.0; self.w1.len()],
            b1: vec![0.0; HIDDEN],
            w2: vec![0.0; self.w2.len()],
            b2: vec![0.0; HIDDEN],
            w3: vec![0.0; self.w3.len()],
            b3: vec![0.0; NODE_CLASSES],
        }
    }

    pub fn count(&self) -> usize {
        self.slices().iter().map(|s| s.len()).sum()
    }

    /// Every array, in a fixed order (for the optimiser and comparisons).
    pub fn slices(&self) -> [&[f32]; 7] {
        [
            &self.w_up, &self.w1, &self.b1, &self.w2, &self.b2, &self.w3, &self.b3,
        ]
    }

    pub fn slices_mut(&mut self) -> [&mut Vec<f32>; 7] {
        [
            &mut self.w_up,
            &mut self.w1,
            &mut self.b1,
            &mut self.w2,
            &mut self.b2,
            &mut self.w3,
            &mut self.b3,
        ]
    }

    /// Where weight slab `slab` of layer 1 lies in `w1`.
    pub(crate) fn w1_slab(&self, slab: usize) -> std::ops::Range<usize> {
        let len = self.dim * HIDDEN;
        slab * len..(slab + 1) * len
    }

    /// Takes `other`'s layer-1 slabs `slabs` and its `W_up`: what the second thread of a
    /// training stepped, in its copy of the weights or of Adam's moments.
    pub(crate) fn take_slabs_and_w_up(&mut self, other: &Params, slabs: &[usize]) {
        for &slab in slabs {
            let r = self.w1_slab(slab);
            self.w1[r.clone()].copy_from_slice(&other.w1[r]);
        }
        self.w_up.copy_from_slice(&other.w_up);
    }

    pub fn fill_zero(&mut self) {
        for s in self.slices_mut() {
            s.fill(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_match_the_design() {
        assert_eq!(parameter_count(384), 65_130);
        assert_eq!(parameter_count(768), 128_874);
        assert_eq!(Params::init(384, 0).count(), 65_130);
    }

    #[test]
    fn init_is_seeded() {
        assert_eq!(Params::init(16, 3), Params::init(16, 3));
        assert_ne!(Params::init(16, 3), Params::init(16, 4));
    }
}
