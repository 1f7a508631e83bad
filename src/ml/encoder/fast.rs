//! BERT's forward pass over packed sentences, from the weights of a loaded [`BertModel`].
//!
//! Why by hand: run as burn modules a batch is padded to its longest sentence, each dense
//! layer is a batched product of one small matrix per sentence, and bias, GELU, masking,
//! softmax, residual and LayerNorm are a dozen tensor ops with a buffer each. Here the dense
//! layers take every token of the batch in one product (burn's matmul), attention sees only a
//! sentence's own tokens, and the rest is one pass per row ([`super::kernels`]). The unit
//! tests hold it to [`BertModel::forward`] on the same weights, padded batches included.

use std::ops::Range;

use burn::tensor::{Device, Tensor};

use super::EncoderError;
use super::kernels::{self, Dense, Norm};
use super::model::{BertConfig, BertModel};

struct Layer {
    /// Query, key and value as one `[hidden, 3 · hidden]` product.
    qkv: Dense,
    output: Dense,
    norm_1: Norm,
    inner: Dense,
    outer: Dense,
    norm_2: Norm,
}

/// The encoder's weights laid out for the packed pass.
pub(crate) struct FastBert {
    word: Vec<f32>,       // [vocab][hidden]
    position: Vec<f32>,   // [max_position][hidden]
    token_type: Vec<f32>, // row 0 only: single-sentence input is all type 0
    norm: Norm,
    layers: Vec<Layer>,
    hidden: usize,
    heads: usize,
}

fn values<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>, EncoderError> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| EncoderError::Output(format!("{e:?}")))
}

fn norm(n: &burn::nn::LayerNorm, eps: f64) -> Result<Norm, EncoderError> {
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

fn bias(l: &burn::nn::Linear) -> Result<Vec<f32>, EncoderError> {
    match &l.bias {
        Some(b) => values(b.val()),
        None => Ok(vec![0.0; l.weight.dims()[1]]),
    }
}

fn dense(l: &burn::nn::Linear, device: &Device) -> Result<Dense, EncoderError> {
    Ok(Dense::new(l.weight.val(), bias(l)?, device))
}

impl FastBert {
    pub fn new(
        model: &BertModel,
        config: &BertConfig,
        device: &Device,
    ) -> Result<Self, EncoderError> {
        let e = &model.embeddings;
        let eps = config.layer_norm_eps;
        let hidden = config.hidden_size;
        let layers = model
            .encoder
            .layers
            .iter()
            .map(|l| {
                let (q, k, v) = (&l.mha.query, &l.mha.key, &l.mha.value);
                let weight = Tensor::cat(vec![q.weight.val(), k.weight.val(), v.weight.val()], 1);
                let qkv_bias = [bias(q)?, bias(k)?, bias(v)?].concat();
                Ok(Layer {
                    qkv: Dense::new(weight, qkv_bias, device),
                    output: dense(&l.mha.output, device)?,
                    norm_1: norm(&l.norm_1, eps)?,
                    inner: dense(&l.pwff.linear_inner, device)?,
                    outer: dense(&l.pwff.linear_outer, device)?,
                    norm_2: norm(&l.norm_2, eps)?,
                })
            })
            .collect::<Result<Vec<_>, EncoderError>>()?;
        let mut token_type = values(e.token_type_embeddings.weight.val())?;
        token_type.truncate(hidden);
        Ok(Self {
            word: values(e.word_embeddings.weight.val())?,
            position: values(e.position_embeddings.weight.val())?,
            token_type,
            norm: norm(&e.layer_norm, eps)?,
            layers,
            hidden,
            heads: config.num_attention_heads,
        })
    }

    /// Final token states of each sentence, packed: the rows of `spans[i]` are sentence `i`'s.
    ///
    /// # Shapes
    /// - sentences: token ids, `[CLS]` … `[SEP]`, at most `max_position_embeddings` each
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
                x.extend(
                    word.iter()
                        .zip(position)
                        .zip(&self.token_type)
                        .map(|((w, p), t)| w + p + t),
                );
            }
        }
        self.norm.forward(&mut x);
        for layer in &self.layers {
            let qkv = layer.qkv.forward(&x)?;
            let context = kernels::attention(&qkv, &spans, self.heads, |_, _| 0.0);
            let mut attended = layer.output.forward(&context)?;
            layer.norm_1.add_forward(&mut attended, &x);
            let mut inner = layer.inner.forward(&attended)?;
            kernels::gelu(&mut inner);
            x = layer.outer.forward(&inner)?;
            layer.norm_2.add_forward(&mut x, &attended);
        }
        debug_assert_eq!(x.len(), spans.last().map_or(0, |s| s.end) * d);
        debug_assert!(self.layers.iter().all(|l| l.qkv.d_out() == 3 * d));
        Ok((x, spans))
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Int, TensorData};

    use super::super::model::tests::tiny_config;
    use super::super::{pooling, tokenize};
    use super::*;

    #[test]
    fn packed_pass_matches_the_burn_module_on_a_padded_batch() {
        let device = crate::ml::cpu_device();
        device.seed(11);
        let config = tiny_config();
        let model = config.init(&device);
        let fast = FastBert::new(&model, &config, &device).unwrap();
        let sentences: [&[u32]; 3] = [&[1, 7, 9, 3, 2], &[1, 4, 2], &[1, 30, 31, 32, 33, 34, 2]];

        let batch = tokenize::pad_batch(&sentences, 0);
        let shape = [batch.batch, batch.seq];
        let ids = Tensor::<2, Int>::from_data(TensorData::new(batch.ids, shape), &device);
        let mask = Tensor::<2>::from_data(TensorData::new(batch.mask, shape), &device);
        let tokens = model.forward(ids, mask.clone().equal_elem(0.0));
        let want = pooling::l2_normalize(pooling::masked_mean(tokens.clone(), mask));
        let want = want.into_data().try_into_vec::<f32>().unwrap();
        let want_tokens = tokens.into_data().try_into_vec::<f32>().unwrap();

        let (states, spans) = fast.forward(&sentences).unwrap();
        let d = config.hidden_size;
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
}
