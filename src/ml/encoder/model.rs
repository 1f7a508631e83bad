//! A BERT encoder (embeddings + post-LayerNorm transformer) built from a Hugging Face
//! `config.json`, on burn's own `TransformerEncoder` so the weights map onto stock modules.

use burn::module::Module;
use burn::nn::transformer::{
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{Embedding, EmbeddingConfig, LayerNorm, LayerNormConfig};
use burn::tensor::{Bool, Device, Int, Tensor};
use serde::Deserialize;

/// The fields of a Hugging Face BERT `config.json` this encoder uses.
#[derive(Debug, Clone, Deserialize, PartialEq)]
pub struct BertConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub max_position_embeddings: usize,
    pub type_vocab_size: usize,
    pub layer_norm_eps: f64,
    #[serde(default = "default_hidden_act")]
    pub hidden_act: String,
    #[serde(default = "default_position_embedding_type")]
    pub position_embedding_type: String,
}

fn default_hidden_act() -> String {
    "gelu".to_owned()
}

fn default_position_embedding_type() -> String {
    "absolute".to_owned()
}

impl BertConfig {
    /// Refuses what this implementation does not compute, rather than computing it wrongly.
    pub fn validate(&self) -> Result<(), String> {
        if self.hidden_act != "gelu" {
            return Err(format!(
                "hidden_act {:?} is not supported (only \"gelu\")",
                self.hidden_act
            ));
        }
        if self.position_embedding_type != "absolute" {
            return Err(format!(
                "position_embedding_type {:?} is not supported (only \"absolute\")",
                self.position_embedding_type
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
        Ok(())
    }

    /// A model with random weights, for burn's store to fill (the tests' reference).
    pub fn init(&self, device: &Device) -> BertModel {
        let embeddings = BertEmbeddings {
            word_embeddings: EmbeddingConfig::new(self.vocab_size, self.hidden_size).init(device),
            position_embeddings: EmbeddingConfig::new(
                self.max_position_embeddings,
                self.hidden_size,
            )
            .init(device),
            token_type_embeddings: EmbeddingConfig::new(self.type_vocab_size, self.hidden_size)
                .init(device),
            layer_norm: LayerNormConfig::new(self.hidden_size)
                .with_epsilon(self.layer_norm_eps)
                .init(device),
        };
        // BERT normalises after each residual (post-LN) and uses the exact (erf) GELU, which is
        // burn's default activation. Dropout is inert on a non-autodiff device.
        let encoder = TransformerEncoderConfig::new(
            self.hidden_size,
            self.intermediate_size,
            self.num_attention_heads,
            self.num_hidden_layers,
        )
        .with_norm_first(false)
        .with_layer_norm_eps(self.layer_norm_eps)
        .init(device);
        BertModel {
            embeddings,
            encoder,
        }
    }
}

/// Word + position + token-type embeddings, then LayerNorm.
#[derive(Module, Debug)]
pub struct BertEmbeddings {
    pub word_embeddings: Embedding,
    pub position_embeddings: Embedding,
    pub token_type_embeddings: Embedding,
    pub layer_norm: LayerNorm,
}

impl BertEmbeddings {
    /// # Shapes
    /// - ids: `[batch, seq]`
    /// - output: `[batch, seq, hidden]`
    pub fn forward(&self, ids: Tensor<2, Int>) -> Tensor<3> {
        let [_, seq] = ids.dims();
        let words = self.word_embeddings.forward(ids); // [batch, seq, hidden]
        // Positions are 0..seq for every row, and single-sentence input is all token type 0,
        // so both are plain rows of their tables, broadcast over the batch.
        let positions = self
            .position_embeddings
            .weight
            .val()
            .narrow(0, 0, seq)
            .unsqueeze_dim::<3>(0); // [1, seq, hidden]
        let token_type = self
            .token_type_embeddings
            .weight
            .val()
            .narrow(0, 0, 1)
            .unsqueeze_dim::<3>(0); // [1, 1, hidden]
        self.layer_norm.forward(words + positions + token_type)
    }
}

/// BERT without its pooler: the sentence embedding is pooled from the token states.
#[derive(Module, Debug)]
pub struct BertModel {
    pub embeddings: BertEmbeddings,
    pub encoder: TransformerEncoder,
}

impl BertModel {
    /// # Shapes
    /// - ids: `[batch, seq]`
    /// - pad: `[batch, seq]`, true where the token is padding
    /// - output: `[batch, seq, hidden]`
    pub fn forward(&self, ids: Tensor<2, Int>, pad: Tensor<2, Bool>) -> Tensor<3> {
        let x = self.embeddings.forward(ids);
        self.encoder
            .forward(TransformerEncoderInput::new(x).mask_pad(pad))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn tiny_config() -> BertConfig {
        BertConfig {
            vocab_size: 50,
            hidden_size: 8,
            num_hidden_layers: 2,
            num_attention_heads: 2,
            intermediate_size: 16,
            max_position_embeddings: 16,
            type_vocab_size: 2,
            layer_norm_eps: 1e-12,
            hidden_act: "gelu".into(),
            position_embedding_type: "absolute".into(),
        }
    }

    #[test]
    fn forward_keeps_batch_and_sequence_shape() {
        let device = crate::ml::cpu_device();
        device.seed(7);
        let model = tiny_config().init(&device);
        let ids = Tensor::<2, Int>::from_ints([[1, 2, 3, 0], [4, 5, 0, 0]], &device);
        let pad = ids.clone().equal_elem(0);
        let out = model.forward(ids, pad);
        assert_eq!(out.dims(), [2, 4, 8]);
    }

    #[test]
    fn padding_does_not_change_real_tokens() {
        // The pad mask must make a padded row equal the same row run alone.
        let device = crate::ml::cpu_device();
        device.seed(7);
        let model = tiny_config().init(&device);
        let alone = Tensor::<2, Int>::from_ints([[1, 2, 3]], &device);
        let padded = Tensor::<2, Int>::from_ints([[1, 2, 3, 0, 0]], &device);
        let a = model
            .forward(alone.clone(), alone.equal_elem(-1))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let b = model
            .forward(padded.clone(), padded.equal_elem(0))
            .slice([0..1, 0..3])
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
    fn unsupported_activation_is_refused() {
        let mut c = tiny_config();
        c.hidden_act = "relu".into();
        assert!(c.validate().is_err());
        assert!(tiny_config().validate().is_ok());
    }
}
