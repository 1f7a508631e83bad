//! The same RGCN as a burn module: plain gather / matmul / scatter-add per relation, as PyG
//! computes it. It is the checked definition the fast pass is compared against (gradients
//! with burn autodiff, in `tests/rgcn.rs`), and the form the trained weights are saved in.

use burn::module::{Module, Param};
use burn::tensor::activation::{log_softmax, relu};
use burn::tensor::{Device, IndexingUpdateOp, Int, Tensor, TensorData};

use crate::ml::graph::{CP_FEATURES, GraphBatch, NODE_CLASSES, NodeInput, RELATIONS};

use super::params::{HIDDEN, Params, ROOT};

/// Parameter names follow PyG's `RGCNConv` (`weight`, `root`, `bias`).
#[derive(Module, Debug)]
pub struct RgcnModule {
    /// `[6, D]`
    pub w_up: Param<Tensor<2>>,
    /// `[19, D, 8]`, `[D, 8]`, `[8]`
    pub conv1_weight: Param<Tensor<3>>,
    pub conv1_root: Param<Tensor<2>>,
    pub conv1_bias: Param<Tensor<1>>,
    /// `[19, 8, 8]`, `[8, 8]`, `[8]`
    pub conv2_weight: Param<Tensor<3>>,
    pub conv2_root: Param<Tensor<2>>,
    pub conv2_bias: Param<Tensor<1>>,
    /// `[8, 10]`, `[10]`
    pub classifier_weight: Param<Tensor<2>>,
    pub classifier_bias: Param<Tensor<1>>,
}

fn param<const D: usize>(v: &[f32], shape: [usize; D], device: &Device) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::from_data(
        TensorData::new(v.to_vec(), shape),
        device,
    ))
}

fn to_vec<const D: usize>(p: &Param<Tensor<D>>) -> Vec<f32> {
    p.val()
        .into_data()
        .try_to_vec::<f32>()
        .expect("float parameters")
}

impl RgcnModule {
    pub fn from_params(p: &Params, device: &Device) -> Self {
        let d = p.dim;
        let (w1, root1) = p.w1.split_at(ROOT * d * HIDDEN);
        let (w2, root2) = p.w2.split_at(ROOT * HIDDEN * HIDDEN);
        Self {
            w_up: param(&p.w_up, [CP_FEATURES, d], device),
            conv1_weight: param(w1, [RELATIONS, d, HIDDEN], device),
            conv1_root: param(root1, [d, HIDDEN], device),
            conv1_bias: param(&p.b1, [HIDDEN], device),
            conv2_weight: param(w2, [RELATIONS, HIDDEN, HIDDEN], device),
            conv2_root: param(root2, [HIDDEN, HIDDEN], device),
            conv2_bias: param(&p.b2, [HIDDEN], device),
            classifier_weight: param(&p.w3, [HIDDEN, NODE_CLASSES], device),
            classifier_bias: param(&p.b3, [NODE_CLASSES], device),
        }
    }

    pub fn to_params(&self) -> Params {
        let mut w1 = to_vec(&self.conv1_weight);
        w1.extend(to_vec(&self.conv1_root));
        let mut w2 = to_vec(&self.conv2_weight);
        w2.extend(to_vec(&self.conv2_root));
        Params {
            dim: self.conv1_root.val().dims()[0],
            w_up: to_vec(&self.w_up),
            w1,
            b1: to_vec(&self.conv1_bias),
            w2,
            b2: to_vec(&self.conv2_bias),
            w3: to_vec(&self.classifier_weight),
            b3: to_vec(&self.classifier_bias),
        }
    }

    /// Logits `[n, 10]` and the second layer's output `[n, 8]`.
    pub fn forward(&self, input: &BatchTensors) -> (Tensor<2>, Tensor<2>) {
        let x = input.text.clone() + input.cp.clone().matmul(self.w_up.val());
        let h1 = conv(
            x,
            self.conv1_weight.val(),
            self.conv1_root.val(),
            self.conv1_bias.val(),
            input,
        );
        let h2 = conv(
            relu(h1),
            self.conv2_weight.val(),
            self.conv2_root.val(),
            self.conv2_bias.val(),
            input,
        );
        let logits = h2.clone().matmul(self.classifier_weight.val())
            + self.classifier_bias.val().unsqueeze::<2>();
        (logits, h2)
    }

    /// Mean cross-entropy over all nodes.
    pub fn loss(&self, input: &BatchTensors) -> Tensor<1> {
        let (logits, _) = self.forward(input);
        let n = input.onehot.dims()[0] as f64;
        (log_softmax(logits, 1) * input.onehot.clone())
            .sum()
            .mul_scalar(-1.0 / n)
    }
}

/// `RGCNConv` with mean aggregation: `x·root + bias + Σ_r mean_{j∈N_r(i)} x_j·W_r`.
fn conv(
    x: Tensor<2>,
    weight: Tensor<3>,
    root: Tensor<2>,
    bias: Tensor<1>,
    input: &BatchTensors,
) -> Tensor<2> {
    let [_, d_in, d_out] = weight.dims();
    let mut out = x.clone().matmul(root) + bias.unsqueeze::<2>();
    for (r, rel) in input.relations.iter().enumerate() {
        let Some(rel) = rel else { continue };
        let w = weight
            .clone()
            .slice([r..r + 1, 0..d_in, 0..d_out])
            .reshape([d_in, d_out]);
        let msg = x.clone().select(0, rel.src.clone()).matmul(w) * rel.coef.clone();
        out = out.select_assign(0, rel.dst.clone(), msg, IndexingUpdateOp::Add);
    }
    out
}

/// One relation's messages: sources, destinations, and 1 / (messages of this relation into
/// the destination).
pub struct RelationTensors {
    pub src: Tensor<1, Int>,
    pub dst: Tensor<1, Int>,
    pub coef: Tensor<2>,
}

/// A [`GraphBatch`] as burn tensors.
pub struct BatchTensors {
    /// `[n, D]` text rows (zero on cp nodes), `[n, 6]` cp features (zero elsewhere).
    pub text: Tensor<2>,
    pub cp: Tensor<2>,
    pub relations: Vec<Option<RelationTensors>>,
    pub onehot: Tensor<2>,
}

impl BatchTensors {
    pub fn new(batch: &GraphBatch, device: &Device) -> Self {
        let n = batch.nodes.len();
        let d = batch.dim;
        let mut text = vec![0f32; n * d];
        let mut cp = vec![0f32; n * CP_FEATURES];
        let mut onehot = vec![0f32; n * NODE_CLASSES];
        for (i, node) in batch.nodes.iter().enumerate() {
            match node.input {
                NodeInput::Text(s) => text[i * d..(i + 1) * d]
                    .copy_from_slice(&batch.text_features[s * d..(s + 1) * d]),
                NodeInput::Cp(f) => cp[i * CP_FEATURES..(i + 1) * CP_FEATURES].copy_from_slice(&f),
            }
            onehot[i * NODE_CLASSES + node.class] = 1.0;
        }
        let messages = batch.messages();
        let mut indeg = vec![0u32; n * RELATIONS];
        for e in &messages {
            indeg[e.dst * RELATIONS + e.rel] += 1;
        }
        let relations = (0..RELATIONS)
            .map(|r| {
                let ms: Vec<_> = messages.iter().filter(|e| e.rel == r).collect();
                if ms.is_empty() {
                    return None;
                }
                let idx = |v: Vec<i64>| {
                    let len = v.len();
                    Tensor::<1, Int>::from_data(TensorData::new(v, [len]), device)
                };
                let coef: Vec<f32> = ms
                    .iter()
                    .map(|e| 1.0 / indeg[e.dst * RELATIONS + r] as f32)
                    .collect();
                let m = coef.len();
                Some(RelationTensors {
                    src: idx(ms.iter().map(|e| e.src as i64).collect()),
                    dst: idx(ms.iter().map(|e| e.dst as i64).collect()),
                    coef: Tensor::from_data(TensorData::new(coef, [m, 1]), device),
                })
            })
            .collect();
        Self {
            text: Tensor::from_data(TensorData::new(text, [n, d]), device),
            cp: Tensor::from_data(TensorData::new(cp, [n, CP_FEATURES]), device),
            relations,
            onehot: Tensor::from_data(TensorData::new(onehot, [n, NODE_CLASSES]), device),
        }
    }
}
