//! The encoder's forward pass over packed sentences, from the weights of a loaded
//! [`BertModel`] (MiniLM) or [`MpnetModel`].
//!
//! Why by hand: run as burn modules a batch is padded to its longest sentence, each dense
//! layer is a batched product of one small matrix per sentence, and bias, GELU, masking,
//! softmax, residual and LayerNorm are a dozen tensor ops with a buffer each. Here the dense
//! layers take every token of the batch in one product over weights packed at load
//! ([`super::dense`], bias and GELU applied as it writes), attention sees only a sentence's
//! own tokens, and the rest is one pass per row ([`super::kernels`]).
//!
//! Both models are post-LayerNorm transformers with the same layer; they differ only in their
//! embeddings (BERT adds a token-type row, MPNet counts positions from `pad_token_id + 1`) and
//! in MPNet's relative-position bias on the attention scores. The unit tests hold the pass to
//! [`BertModel::forward`] and [`MpnetModel::forward`] on the same weights, padded batches
//! included.

use std::ops::Range;

use burn::nn::{LayerNorm, Linear};
use burn::tensor::Tensor;

use super::EncoderError;
use super::dense::{Activation, Dense};
use super::kernels::{self, Norm};
use super::model::{BertConfig, BertModel};
use super::mpnet::{MpnetConfig, MpnetModel, relative_bucket};

struct Layer {
    /// Query, key and value as one `[hidden, 3 · hidden]` product.
    qkv: Dense,
    output: Dense,
    norm_1: Norm,
    inner: Dense,
    outer: Dense,
    norm_2: Norm,
}

/// The linear and norm modules of one post-LN layer, whatever the model calls them.
struct LayerWeights<'a> {
    q: &'a Linear,
    k: &'a Linear,
    v: &'a Linear,
    output: &'a Linear,
    norm_1: &'a LayerNorm,
    inner: &'a Linear,
    outer: &'a Linear,
    norm_2: &'a LayerNorm,
}

impl Layer {
    fn new(w: LayerWeights<'_>, eps: f64) -> Result<Self, EncoderError> {
        let weight = Tensor::cat(
            vec![w.q.weight.val(), w.k.weight.val(), w.v.weight.val()],
            1,
        );
        let qkv_bias = [bias(w.q)?, bias(w.k)?, bias(w.v)?].concat();
        Ok(Self {
            qkv: Dense::new(weight, qkv_bias)?,
            output: dense(w.output)?,
            norm_1: norm(w.norm_1, eps)?,
            inner: dense(w.inner)?,
            outer: dense(w.outer)?,
            norm_2: norm(w.norm_2, eps)?,
        })
    }
}

/// MPNet's relative-position bias, looked up by distance instead of by bucket: the bucket of
/// every distance a sentence can have is computed once here, not once per score.
struct RelativeBias {
    /// `[heads][2 · max_len − 1]`: head `h`, key `r` tokens after the query (`r` from
    /// `−(max_len − 1)`), at `h · (2 · max_len − 1) + r + max_len − 1`, so one query's scores
    /// read one contiguous run.
    by_distance: Vec<f32>,
    max_len: usize,
}

impl RelativeBias {
    /// # Shapes
    /// - table: `[buckets][heads]`, row-major
    fn new(table: &[f32], buckets: usize, heads: usize, max_len: usize) -> Self {
        let width = 2 * max_len - 1;
        let mut by_distance = vec![0f32; heads * width];
        for (at, r) in (-(max_len as i64 - 1)..max_len as i64).enumerate() {
            let bucket = relative_bucket(r, buckets);
            for h in 0..heads {
                by_distance[h * width + at] = table[bucket * heads + h];
            }
        }
        Self {
            by_distance,
            max_len,
        }
    }

    #[inline(always)]
    fn get(&self, head: usize, relative: isize) -> f32 {
        let width = 2 * self.max_len - 1;
        self.by_distance[head * width + (relative + self.max_len as isize - 1) as usize]
    }
}

/// The encoder's weights laid out for the packed pass.
pub(crate) struct FastEncoder {
    word: Vec<f32>, // [vocab][hidden]
    /// `[max_len][hidden]`: the row of each token position, from MPNet's offset on.
    position: Vec<f32>,
    /// BERT's token-type row 0 (single-sentence input is all type 0); MPNet has none.
    token_type: Option<Vec<f32>>,
    norm: Norm,
    layers: Vec<Layer>,
    /// MPNet's; `None` for BERT.
    relative: Option<RelativeBias>,
    hidden: usize,
    heads: usize,
}

fn values<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>, EncoderError> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| EncoderError::Output(format!("{e:?}")))
}

fn norm(n: &LayerNorm, eps: f64) -> Result<Norm, EncoderError> {
    let gamma = values(n.gamma.val())?;
    let beta = match &n.beta {
        Some(b) => values(b.val())?,
        None => vec![0.0; gamma.len()],
    };
    Ok(Norm {
        gamma,
        beta,
        eps: eps as f32,
    })
}

fn bias(l: &Linear) -> Result<Vec<f32>, EncoderError> {
    match &l.bias {
        Some(b) => values(b.val()),
        None => Ok(vec![0.0; l.weight.dims()[1]]),
    }
}

fn dense(l: &Linear) -> Result<Dense, EncoderError> {
    Dense::new(l.weight.val(), bias(l)?)
}

impl FastEncoder {
    pub fn bert(model: &BertModel, config: &BertConfig) -> Result<Self, EncoderError> {
        let e = &model.embeddings;
        let eps = config.layer_norm_eps;
        let hidden = config.hidden_size;
        let layers = model
            .encoder
            .layers
            .iter()
            .map(|l| {
                let weights = LayerWeights {
                    q: &l.mha.query,
                    k: &l.mha.key,
                    v: &l.mha.value,
                    output: &l.mha.output,
                    norm_1: &l.norm_1,
                    inner: &l.pwff.linear_inner,
                    outer: &l.pwff.linear_outer,
                    norm_2: &l.norm_2,
                };
                Layer::new(weights, eps)
            })
            .collect::<Result<Vec<_>, EncoderError>>()?;
        let mut token_type = values(e.token_type_embeddings.weight.val())?;
        token_type.truncate(hidden);
        Ok(Self {
            word: values(e.word_embeddings.weight.val())?,
            position: values(e.position_embeddings.weight.val())?,
            token_type: Some(token_type),
            norm: norm(&e.layer_norm, eps)?,
            layers,
            relative: None,
            hidden,
            heads: config.num_attention_heads,
        })
    }

    pub fn mpnet(model: &MpnetModel, config: &MpnetConfig) -> Result<Self, EncoderError> {
        let e = &model.embeddings;
        let eps = config.layer_norm_eps;
        let (hidden, heads) = (config.hidden_size, config.num_attention_heads);
        let layers = model
            .encoder
            .layer
            .iter()
            .map(|l| {
                let attn = &l.attention.attn;
                let weights = LayerWeights {
                    q: &attn.q,
                    k: &attn.k,
                    v: &attn.v,
                    output: &attn.o,
                    norm_1: &l.attention.layer_norm,
                    inner: &l.intermediate.dense,
                    outer: &l.output.dense,
                    norm_2: &l.output.layer_norm,
                };
                Layer::new(weights, eps)
            })
            .collect::<Result<Vec<_>, EncoderError>>()?;
        // Real tokens take the rows from pad_token_id + 1 on, as in `MpnetEmbeddings`.
        let mut position = values(e.position_embeddings.weight.val())?;
        position.drain(..(config.pad_token_id + 1) * hidden);
        let table = values(model.encoder.relative_attention_bias.weight.val())?;
        let relative = RelativeBias::new(
            &table,
            config.relative_attention_num_buckets,
            heads,
            config.max_tokens(),
        );
        Ok(Self {
            word: values(e.word_embeddings.weight.val())?,
            position,
            token_type: None,
            norm: norm(&e.layer_norm, eps)?,
            layers,
            relative: Some(relative),
            hidden,
            heads,
        })
    }

    /// Final token states of each sentence, packed: the rows of `spans[i]` are sentence `i`'s.
    ///
    /// # Shapes
    /// - sentences: token ids, special tokens included, at most as many as the position
    ///   table has rows
    /// - output: `[total tokens][hidden]`
    pub fn forward(
        &self,
        sentences: &[&[u32]],
    ) -> Result<(Vec<f32>, Vec<Range<usize>>), EncoderError> {
        let d = self.hidden;
        let spans = kernels::spans(sentences.iter().map(|s| s.len()));
        let mut x = Vec::with_capacity(spans.last().map_or(0, |s| s.end) * d);
        for ids in sentences {
            for (pos, &id) in ids.iter().enumerate() {
                let word = &self.word[id as usize * d..][..d];
                let position = &self.position[pos * d..][..d];
                let sum = word.iter().zip(position).map(|(w, p)| w + p);
                match &self.token_type {
                    Some(t) => x.extend(sum.zip(t).map(|(s, t)| s + t)),
                    None => x.extend(sum),
                }
            }
        }
        self.norm.forward(&mut x);
        for layer in &self.layers {
            let qkv = layer.qkv.forward(&x, Activation::None);
            // Two instances of the kernel, so BERT's pass keeps a bias that compiles away.
            let context = match &self.relative {
                None => kernels::attention(&qkv, &spans, self.heads, |_, _| 0.0),
                Some(r) => kernels::attention(&qkv, &spans, self.heads, |h, rel| r.get(h, rel)),
            };
            let mut attended = layer.output.forward(&context, Activation::None);
            layer.norm_1.add_forward(&mut attended, &x);
            let inner = layer.inner.forward(&attended, Activation::Gelu);
            x = layer.outer.forward(&inner, Activation::None);
            layer.norm_2.add_forward(&mut x, &attended);
        }
        debug_assert_eq!(x.len(), spans.last().map_or(0, |s| s.end) * d);
        debug_assert!(self.layers.iter().all(|l| l.qkv.d_out() == 3 * d));
        Ok((x, spans))
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Bool, Device, Int, TensorData};

    use super::super::{pooling, tokenize};
    use super::*;

    /// Holds `fast` to `module` (a burn model's forward over a padded batch, padded with
    /// `pad_id`) on the same sentences: every real token's state and every pooled vector.
    fn assert_packed_matches_padded(
        fast: &FastEncoder,
        module: impl Fn(Tensor<2, Int>, Tensor<2, Bool>) -> Tensor<3>,
        pad_id: u32,
        device: &Device,
    ) {
        // Three lengths, so two of the sentences are padded in the module's batch.
        let sentences: [&[u32]; 3] = [&[0, 7, 9, 3, 2], &[0, 4, 2], &[0, 30, 31, 32, 33, 34, 2]];
        let batch = tokenize::pad_batch(&sentences, pad_id);
        let shape = [batch.batch, batch.seq];
        let ids = Tensor::<2, Int>::from_data(TensorData::new(batch.ids, shape), device);
        let mask = Tensor::<2>::from_data(TensorData::new(batch.mask, shape), device);
        let tokens = module(ids, mask.clone().equal_elem(0.0));
        let d = tokens.dims()[2];
        let want = pooling::l2_normalize(pooling::masked_mean(tokens.clone(), mask));
        let want = want.into_data().try_into_vec::<f32>().unwrap();
        let want_tokens = tokens.into_data().try_into_vec::<f32>().unwrap();

        let (states, spans) = fast.forward(&sentences).unwrap();
        let mut worst = 0f32;
        for (s, span) in spans.iter().enumerate() {
            for (t, row) in states[span.start * d..span.end * d].chunks(d).enumerate() {
                let w = &want_tokens[(s * batch.seq + t) * d..][..d];
                for (a, b) in row.iter().zip(w) {
                    worst = worst.max((a - b).abs());
                }
            }
        }
        assert!(worst < 1e-5, "token states differ by {worst}");
        let pooled = kernels::mean_pool_normalize(&states, &spans, d);
        for (got, want) in pooled.iter().zip(want.chunks(d)) {
            for (a, b) in got.iter().zip(want) {
                assert!((a - b).abs() < 1e-5, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn packed_pass_matches_the_burn_module_on_a_padded_batch() {
        let device = crate::ml::cpu_device();
        device.seed(11);
        let config = super::super::model::tests::tiny_config();
        let model = config.init(&device);
        let fast = FastEncoder::bert(&model, &config).unwrap();
        assert_packed_matches_padded(&fast, |ids, pad| model.forward(ids, pad), 0, &device);
    }

    #[test]
    fn packed_mpnet_pass_matches_the_burn_module_on_a_padded_batch() {
        let device = crate::ml::cpu_device();
        device.seed(13);
        let config = super::super::mpnet::tests::tiny_config();
        // burn draws the bias table from N(0, 1) like any embedding: large enough next to
        // the scores that a wrong bucket or direction shows.
        let model = config.init(&device);
        let fast = FastEncoder::mpnet(&model, &config).unwrap();
        let pad_id = config.pad_token_id as u32;
        assert_packed_matches_padded(&fast, |ids, pad| model.forward(ids, pad), pad_id, &device);
    }

    #[test]
    fn the_bias_by_distance_is_the_bucket_table() {
        // Two heads, 32 buckets; entry (bucket, head) = 100 · bucket + head.
        let table: Vec<f32> = (0..32)
            .flat_map(|b| (0..2).map(move |h| (100 * b + h) as f32))
            .collect();
        let bias = RelativeBias::new(&table, 32, 2, 300);
        for r in [-299, -128, -64, -9, -8, -1, 0, 1, 7, 8, 16, 127, 128, 299] {
            for h in 0..2 {
                let want = (100 * relative_bucket(r as i64, 32) + h) as f32;
                assert_eq!(bias.get(h, r), want, "head {h}, distance {r}");
            }
        }
    }
}
