//! MPNet (`all-mpnet-base-v2`): a post-LayerNorm transformer like BERT, but with its own
//! embedding layout (no token types; positions counted from `pad_token_id + 1`) and a learned
//! relative-position bias added to every layer's attention scores. The bias is one table of
//! `relative_attention_num_buckets × heads`, shared by all layers, indexed by a bucket of the
//! distance between key and query (exact up to 8 tokens, log-spaced up to 128, by direction).
//!
//! Field names follow the Hugging Face checkpoint, so loading needs only the LayerNorm rename.

use burn::module::Module;
use burn::nn::{Embedding, EmbeddingConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{gelu, softmax};
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use serde::Deserialize;

/// Distances at or beyond this share the last bucket of their direction (fixed in MPNet, not
/// part of `config.json`).
const MAX_DISTANCE: usize = 128;

/// What padded keys get before the softmax: far below any real score, and finite, so a row
/// never becomes NaN.
const MASKED_SCORE: f32 = -1.0e9;

/// The fields of a Hugging Face MPNet `config.json` this encoder uses.
#[derive(Debug, Clone, Deserialize, PartialEq)]
pub struct MpnetConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub max_position_embeddings: usize,
    pub layer_norm_eps: f64,
    pub pad_token_id: usize,
    pub relative_attention_num_buckets: usize,
    #[serde(default = "default_hidden_act")]
    pub hidden_act: String,
}

fn default_hidden_act() -> String {
    "gelu".to_owned()
}

impl MpnetConfig {
    /// Refuses what this implementation does not compute, rather than computing it wrongly.
    pub fn validate(&self) -> Result<(), String> {
        if self.hidden_act != "gelu" {
            return Err(format!(
                "hidden_act {:?} is not supported (only \"gelu\")",
                self.hidden_act
            ));
        }
        if self.num_attention_heads == 0
            || !self.hidden_size.is_multiple_of(self.num_attention_heads)
        {
            return Err(format!(
                "hidden_size {} is not a multiple of num_attention_heads {}",
                self.hidden_size, self.num_attention_heads
            ));
        }
        if self.relative_attention_num_buckets < 4 {
            return Err("relative_attention_num_buckets must be at least 4".into());
        }
        if self.max_position_embeddings <= self.pad_token_id + 1 {
            return Err("max_position_embeddings leaves no room after pad_token_id".into());
        }
        Ok(())
    }

    /// Longest input the position table allows (positions start after the pad id).
    pub fn max_tokens(&self) -> usize {
        self.max_position_embeddings - self.pad_token_id - 1
    }

    /// A model with random weights, for burn's store to fill (the tests' reference).
    pub fn init(&self, device: &Device) -> MpnetModel {
        let hidden = self.hidden_size;
        let norm = || {
            LayerNormConfig::new(hidden)
                .with_epsilon(self.layer_norm_eps)
                .init(device)
        };
        let linear = |i, o| LinearConfig::new(i, o).init(device);
        let layer = (0..self.num_hidden_layers)
            .map(|_| MpnetLayer {
                attention: MpnetAttention {
                    attn: SelfAttention {
                        q: linear(hidden, hidden),
                        k: linear(hidden, hidden),
                        v: linear(hidden, hidden),
                        o: linear(hidden, hidden),
                        heads: self.num_attention_heads,
                    },
                    layer_norm: norm(),
                },
                intermediate: Dense {
                    dense: linear(hidden, self.intermediate_size),
                },
                output: DenseNorm {
                    dense: linear(self.intermediate_size, hidden),
                    layer_norm: norm(),
                },
            })
            .collect();
        MpnetModel {
            embeddings: MpnetEmbeddings {
                word_embeddings: EmbeddingConfig::new(self.vocab_size, hidden).init(device),
                position_embeddings: EmbeddingConfig::new(self.max_position_embeddings, hidden)
                    .init(device),
                layer_norm: norm(),
                first_position: self.pad_token_id + 1,
            },
            encoder: MpnetEncoder {
                layer,
                relative_attention_bias: EmbeddingConfig::new(
                    self.relative_attention_num_buckets,
                    self.num_attention_heads,
                )
                .init(device),
                buckets: self.relative_attention_num_buckets,
            },
        }
    }
}

/// Word + position embeddings, then LayerNorm.
#[derive(Module, Debug)]
pub struct MpnetEmbeddings {
    pub word_embeddings: Embedding,
    pub position_embeddings: Embedding,
    pub layer_norm: LayerNorm,
    first_position: usize,
}

impl MpnetEmbeddings {
    /// # Shapes
    /// - ids: `[batch, seq]`
    /// - output: `[batch, seq, hidden]`
    pub fn forward(&self, ids: Tensor<2, Int>) -> Tensor<3> {
        let [_, seq] = ids.dims();
        let words = self.word_embeddings.forward(ids);
        // MPNet numbers real tokens from pad_token_id + 1. Batches are padded on the right, so
        // every row's real tokens sit at 0..len and take the same rows of the table; what the
        // padding gets is never seen (it is masked as a key and left out of the pooling).
        let positions = self
            .position_embeddings
            .weight
            .val()
            .narrow(0, self.first_position, seq)
            .unsqueeze_dim::<3>(0); // [1, seq, hidden]
        self.layer_norm.forward(words + positions)
    }
}

/// Multi-head self-attention whose scores take an additive bias.
#[derive(Module, Debug)]
pub struct SelfAttention {
    pub q: Linear,
    pub k: Linear,
    pub v: Linear,
    pub o: Linear,
    heads: usize,
}

impl SelfAttention {
    /// # Shapes
    /// - x: `[batch, seq, hidden]`
    /// - bias: `[1, heads, seq, seq]` (relative positions) plus the pad mask, broadcast
    /// - output: `[batch, seq, hidden]`
    fn forward(&self, x: Tensor<3>, bias: Tensor<4>) -> Tensor<3> {
        let [batch, seq, hidden] = x.dims();
        let d_head = hidden / self.heads;
        let split = |t: Tensor<3>| t.reshape([batch, seq, self.heads, d_head]).swap_dims(1, 2);
        let q = split(self.q.forward(x.clone()));
        let k = split(self.k.forward(x.clone()));
        let v = split(self.v.forward(x));
        let scores = q.matmul(k.transpose()).div_scalar((d_head as f32).sqrt()) + bias;
        let context = softmax(scores, 3)
            .matmul(v)
            .swap_dims(1, 2)
            .reshape([batch, seq, hidden]);
        self.o.forward(context)
    }
}

#[derive(Module, Debug)]
pub struct MpnetAttention {
    pub attn: SelfAttention,
    pub layer_norm: LayerNorm,
}

#[derive(Module, Debug)]
pub struct Dense {
    pub dense: Linear,
}

#[derive(Module, Debug)]
pub struct DenseNorm {
    pub dense: Linear,
    pub layer_norm: LayerNorm,
}

/// Attention and feed-forward, each followed by residual + LayerNorm (post-LN, exact GELU).
#[derive(Module, Debug)]
pub struct MpnetLayer {
    pub attention: MpnetAttention,
    pub intermediate: Dense,
    pub output: DenseNorm,
}

impl MpnetLayer {
    fn forward(&self, x: Tensor<3>, bias: Tensor<4>) -> Tensor<3> {
        let attended = self.attention.attn.forward(x.clone(), bias);
        let x = self.attention.layer_norm.forward(attended + x);
        let inner = gelu(self.intermediate.dense.forward(x.clone()));
        self.output
            .layer_norm
            .forward(self.output.dense.forward(inner) + x)
    }
}

#[derive(Module, Debug)]
pub struct MpnetEncoder {
    pub layer: Vec<MpnetLayer>,
    /// `[buckets, heads]`, one table for all layers.
    pub relative_attention_bias: Embedding,
    buckets: usize,
}

impl MpnetEncoder {
    /// The relative-position bias for a sequence of `seq` tokens.
    ///
    /// # Shapes
    /// - output: `[1, heads, seq, seq]`
    fn position_bias(&self, seq: usize, device: &Device) -> Tensor<4> {
        let ids: Vec<i64> = (0..seq)
            .flat_map(|query| {
                (0..seq).map(move |key| relative_bucket(key as i64 - query as i64, self.buckets))
            })
            .map(|b| b as i64)
            .collect();
        let ids = Tensor::<1, Int>::from_data(TensorData::new(ids, [seq * seq]), device);
        let table = self.relative_attention_bias.weight.val(); // [buckets, heads]
        let [_, heads] = table.dims();
        table
            .select(0, ids) // [seq * seq, heads]
            .reshape([seq, seq, heads])
            .permute([2, 0, 1])
            .unsqueeze_dim::<4>(0)
    }
}

/// The bucket of a key `relative` tokens after the query (negative: before it). Half the
/// buckets are for keys before the query and half for keys after; in each half, the first
/// quarter of the buckets are exact distances, the rest log-spaced up to [`MAX_DISTANCE`].
///
/// The logarithm is taken in `f32` and truncated, as the reference implementation does in
/// single precision, so distances on a bucket boundary (16, 32, 64) land where its do.
pub fn relative_bucket(relative: i64, buckets: usize) -> usize {
    let half = buckets / 2;
    let exact = half / 2;
    let distance = relative.unsigned_abs() as usize;
    let side = if relative > 0 { half } else { 0 };
    let within = if distance < exact {
        distance
    } else {
        let span = (MAX_DISTANCE as f64 / exact as f64).ln() as f32;
        let log = (distance as f32 / exact as f32).ln() / span * (half - exact) as f32;
        (exact + log as usize).min(half - 1)
    };
    side + within
}

/// MPNet without its pooler: the sentence embedding is pooled from the token states.
#[derive(Module, Debug)]
pub struct MpnetModel {
    pub embeddings: MpnetEmbeddings,
    pub encoder: MpnetEncoder,
}

impl MpnetModel {
    /// # Shapes
    /// - ids: `[batch, seq]`
    /// - pad: `[batch, seq]`, true where the token is padding
    /// - output: `[batch, seq, hidden]`
    pub fn forward(&self, ids: Tensor<2, Int>, pad: Tensor<2, Bool>) -> Tensor<3> {
        let [batch, seq] = ids.dims();
        let device = ids.device();
        let mut x = self.embeddings.forward(ids);
        // One bias for all layers: relative positions, plus "never attend to padding".
        let masked = Tensor::<2>::zeros([batch, seq], &device)
            .mask_fill(pad, MASKED_SCORE)
            .reshape([batch, 1, 1, seq]);
        let bias = self.encoder.position_bias(seq, &device) + masked; // [batch, heads, seq, seq]
        for layer in &self.encoder.layer {
            x = layer.forward(x, bias.clone());
        }
        x
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn tiny_config() -> MpnetConfig {
        MpnetConfig {
            vocab_size: 50,
            hidden_size: 8,
            num_hidden_layers: 2,
            num_attention_heads: 2,
            intermediate_size: 16,
            max_position_embeddings: 20,
            layer_norm_eps: 1e-5,
            pad_token_id: 1,
            relative_attention_num_buckets: 32,
            hidden_act: "gelu".into(),
        }
    }

    #[test]
    fn buckets_are_exact_near_and_log_spaced_far_by_direction() {
        // Keys before the query (and the query itself) use buckets 0..16, keys after 16..32.
        let b = |r| relative_bucket(r, 32);
        assert_eq!(
            (0..8).map(|r| b(-r)).collect::<Vec<_>>(),
            (0..8).collect::<Vec<_>>()
        );
        assert_eq!(
            (1..8).map(b).collect::<Vec<_>>(),
            (17..24).collect::<Vec<_>>()
        );
        // 8 + trunc(8 * ln(d / 8) / ln 16): 8 -> 8, 15 -> 9, 16 -> 10, 32 -> 12, 64 -> 14.
        assert_eq!(
            [8, 15, 16, 31, 32, 63, 64].map(|d| b(-d)),
            [8, 9, 10, 11, 12, 13, 14]
        );
        assert_eq!([16, 32, 64].map(b), [26, 28, 30]);
        // 128 and beyond share the last bucket of their side.
        assert_eq!([127, 128, 1000].map(|d| b(-d)), [15, 15, 15]);
        assert_eq!(b(5000), 31);
    }

    #[test]
    fn padding_does_not_change_real_tokens() {
        let device = crate::ml::cpu_device();
        device.seed(7);
        let model = tiny_config().init(&device);
        let alone = Tensor::<2, Int>::from_ints([[0, 5, 6, 2]], &device);
        let padded = Tensor::<2, Int>::from_ints([[0, 5, 6, 2, 1, 1]], &device);
        let a = model
            .forward(alone.clone(), alone.equal_elem(1))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let b = model
            .forward(padded.clone(), padded.equal_elem(1))
            .slice([0..1, 0..4])
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(diff < 1e-5, "max diff {diff}");
    }

    #[test]
    fn the_position_table_bounds_the_input_length() {
        let c = tiny_config();
        assert_eq!(c.max_tokens(), 18);
        assert!(c.validate().is_ok());
        let mut bad = c.clone();
        bad.hidden_act = "relu".into();
        assert!(bad.validate().is_err());
    }
}
