//! The encoder's forward pass over packed sentences, from the tensors of a BERT (MiniLM) or
//! MPNet `model.safetensors` ([`super::weights`]).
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
//! [`super::BertModel::forward`] and [`super::MpnetModel::forward`] on the same tensors, loaded
//! into the burn modules by burn's store, padded batches included.

use std::ops::Range;

use super::EncoderError;
use super::dense::{Activation, Dense, PackedRows};
use super::kernels::{self, Norm};
use super::model::BertConfig;
use super::mpnet::{MpnetConfig, relative_bucket};
use super::weights::Tensors;

struct Layer {
    /// Query, key and value as one `[hidden, 3 · hidden]` product.
    qkv: Dense,
    output: Dense,
    norm_1: Norm,
    inner: Dense,
    outer: Dense,
    norm_2: Norm,
}

/// Where one post-LN layer's linear and norm modules sit under `encoder.layer.{i}`, whatever
/// the model calls them.
struct LayerNames {
    q: &'static str,
    k: &'static str,
    v: &'static str,
    output: &'static str,
    norm_1: &'static str,
    inner: &'static str,
    outer: &'static str,
    norm_2: &'static str,
}

const BERT_LAYER: LayerNames = LayerNames {
    q: "attention.self.query",
    k: "attention.self.key",
    v: "attention.self.value",
    output: "attention.output.dense",
    norm_1: "attention.output.LayerNorm",
    inner: "intermediate.dense",
    outer: "output.dense",
    norm_2: "output.LayerNorm",
};

const MPNET_LAYER: LayerNames = LayerNames {
    q: "attention.attn.q",
    k: "attention.attn.k",
    v: "attention.attn.v",
    output: "attention.attn.o",
    norm_1: "attention.LayerNorm",
    inner: "intermediate.dense",
    outer: "output.dense",
    norm_2: "output.LayerNorm",
};

/// The sizes every layer shares.
#[derive(Clone, Copy)]
struct LayerShape {
    hidden: usize,
    intermediate: usize,
    eps: f64,
}

impl LayerShape {
    fn new(hidden: usize, intermediate: usize, eps: f64) -> Self {
        Self {
            hidden,
            intermediate,
            eps,
        }
    }
}

impl Layer {
    /// `scratch` holds each weight as the file has it, before it is packed.
    fn new(
        t: &impl Tensors,
        layer: usize,
        names: &LayerNames,
        shape: LayerShape,
        scratch: &mut Vec<f32>,
    ) -> Result<Self, String> {
        let LayerShape {
            hidden: d,
            intermediate,
            eps,
        } = shape;
        let name = |module: &str| format!("encoder.layer.{layer}.{module}");
        // PyTorch's `[out][in]` weights of q, k and v, one after the other, are the
        // `[3 · hidden][hidden]` weight of the joint product.
        scratch.clear();
        let mut qkv_bias = Vec::with_capacity(3 * d);
        for module in [names.q, names.k, names.v] {
            t.read_into(&format!("{}.weight", name(module)), &[d, d], scratch)?;
            t.read_into(&format!("{}.bias", name(module)), &[d], &mut qkv_bias)?;
        }
        Ok(Self {
            qkv: Dense::from_out_rows(scratch, d, qkv_bias),
            output: dense(t, &name(names.output), [d, d], scratch)?,
            norm_1: norm(t, &name(names.norm_1), d, eps)?,
            inner: dense(t, &name(names.inner), [d, intermediate], scratch)?,
            outer: dense(t, &name(names.outer), [intermediate, d], scratch)?,
            norm_2: norm(t, &name(names.norm_2), d, eps)?,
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

/// `{prefix}.weight` and `{prefix}.bias` of a LayerNorm over `d` values.
fn norm(t: &impl Tensors, prefix: &str, d: usize, eps: f64) -> Result<Norm, String> {
    Ok(Norm {
        gamma: t.get(&format!("{prefix}.weight"), &[d])?,
        beta: t.get(&format!("{prefix}.bias"), &[d])?,
        eps: eps as f32,
    })
}

/// The linear layer `{prefix}` from `d_in` to `d_out` values, its weight read through
/// `scratch`.
fn dense(
    t: &impl Tensors,
    prefix: &str,
    [d_in, d_out]: [usize; 2],
    scratch: &mut Vec<f32>,
) -> Result<Dense, String> {
    scratch.clear();
    t.read_into(&format!("{prefix}.weight"), &[d_out, d_in], scratch)?;
    let bias = t.get(&format!("{prefix}.bias"), &[d_out])?;
    Ok(Dense::from_out_rows(scratch, d_in, bias))
}

/// What both models read alike: the word table, the embeddings' LayerNorm and `count` layers.
/// One buffer takes every layer weight before it is packed, not a fresh one each (whose pages
/// would each fault on first use).
fn common(
    t: &impl Tensors,
    names: &LayerNames,
    vocab: usize,
    count: usize,
    shape: LayerShape,
) -> Result<(Vec<f32>, Norm, Vec<Layer>), String> {
    let word = t.get("embeddings.word_embeddings.weight", &[vocab, shape.hidden])?;
    let norm = norm(t, "embeddings.LayerNorm", shape.hidden, shape.eps)?;
    let mut scratch = Vec::new();
    let layers = (0..count)
        .map(|i| Layer::new(t, i, names, shape, &mut scratch))
        .collect::<Result<_, _>>()?;
    Ok((word, norm, layers))
}

impl FastEncoder {
    /// A BERT model (MiniLM) from its tensors, under Hugging Face's names.
    pub fn bert(t: &impl Tensors, config: &BertConfig) -> Result<Self, String> {
        let hidden = config.hidden_size;
        let shape = LayerShape::new(hidden, config.intermediate_size, config.layer_norm_eps);
        let (vocab, count) = (config.vocab_size, config.num_hidden_layers);
        let (word, norm, layers) = common(t, &BERT_LAYER, vocab, count, shape)?;
        let positions = [config.max_position_embeddings, hidden];
        let token_types = [config.type_vocab_size, hidden];
        let mut token_type = t.get("embeddings.token_type_embeddings.weight", &token_types)?;
        token_type.truncate(hidden);
        Ok(Self {
            word,
            position: t.get("embeddings.position_embeddings.weight", &positions)?,
            token_type: Some(token_type),
            norm,
            layers,
            relative: None,
            hidden,
            heads: config.num_attention_heads,
        })
    }

    /// An MPNet model from its tensors, under Hugging Face's names.
    pub fn mpnet(t: &impl Tensors, config: &MpnetConfig) -> Result<Self, String> {
        let (hidden, heads) = (config.hidden_size, config.num_attention_heads);
        let shape = LayerShape::new(hidden, config.intermediate_size, config.layer_norm_eps);
        let (vocab, count) = (config.vocab_size, config.num_hidden_layers);
        let (word, norm, layers) = common(t, &MPNET_LAYER, vocab, count, shape)?;
        // Real tokens take the rows from pad_token_id + 1 on, as in `MpnetEmbeddings`.
        let positions = [config.max_position_embeddings, hidden];
        let mut position = t.get("embeddings.position_embeddings.weight", &positions)?;
        position.drain(..(config.pad_token_id + 1) * hidden);
        let buckets = config.relative_attention_num_buckets;
        let table = t.get("encoder.relative_attention_bias.weight", &[buckets, heads])?;
        let relative = RelativeBias::new(&table, buckets, heads, config.max_tokens());
        Ok(Self {
            word,
            position,
            token_type: None,
            norm,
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
        // Every layer's buffers are the same size: allocated by the first, reused after.
        let mut packed = PackedRows::default();
        let (mut qkv, mut attended, mut inner) = (Vec::new(), Vec::new(), Vec::new());
        let plain = Activation::None;
        for layer in &self.layers {
            let Layer {
                qkv: to_qkv,
                output,
                norm_1,
                inner: to_inner,
                outer,
                norm_2,
            } = layer;
            to_qkv.forward_into(&x, plain, &mut packed, &mut qkv);
            // Two instances of the kernel, so BERT's pass keeps a bias that compiles away.
            let context = match &self.relative {
                None => kernels::attention(&qkv, &spans, self.heads, |_, _| 0.0),
                Some(r) => kernels::attention(&qkv, &spans, self.heads, |h, rel| r.get(h, rel)),
            };
            output.forward_into(&context, plain, &mut packed, &mut attended);
            norm_1.add_forward(&mut attended, &x);
            to_inner.forward_into(&attended, Activation::Gelu, &mut packed, &mut inner);
            outer.forward_into(&inner, plain, &mut packed, &mut x);
            norm_2.add_forward(&mut x, &attended);
        }
        debug_assert_eq!(x.len(), spans.last().map_or(0, |s| s.end) * d);
        debug_assert!(self.layers.iter().all(|l| l.qkv.d_out() == 3 * d));
        Ok((x, spans))
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

    use super::super::loader::reference;
    use super::super::weights::tests::RandomTensors;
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

    // Each constructor draws its tensors from `RandomTensors`, and burn's store loads the
    // burn module from the same tensors, written out as a file: so a name, shape or layout the
    // constructor gets wrong shows as well as a wrong pass. The store's check that it filled
    // every parameter means the constructor asked for all of them.

    #[test]
    fn packed_pass_matches_the_burn_module_on_a_padded_batch() {
        let device = crate::ml::cpu_device();
        let config = super::super::model::tests::tiny_config();
        let tensors = RandomTensors::new(11);
        let fast = FastEncoder::bert(&tensors, &config).unwrap();
        let model = reference::bert(tensors.to_safetensors(), &config, &device);
        assert_packed_matches_padded(&fast, |ids, pad| model.forward(ids, pad), 0, &device);
    }

    #[test]
    fn packed_mpnet_pass_matches_the_burn_module_on_a_padded_batch() {
        let device = crate::ml::cpu_device();
        let config = super::super::mpnet::tests::tiny_config();
        // The bias table drawn from [−1, 1): large enough next to the scores that a wrong
        // bucket or direction shows.
        let tensors = RandomTensors::new(13);
        let fast = FastEncoder::mpnet(&tensors, &config).unwrap();
        let model = reference::mpnet(tensors.to_safetensors(), &config, &device);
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
