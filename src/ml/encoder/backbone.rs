//! The transformer under the pooling: BERT (MiniLM) or MPNet, chosen by `config.json`.

use burn::store::{ApplyResult, ModuleSnapshot, SafetensorsStore, SafetensorsStoreError};
use burn::tensor::{Bool, Int, Tensor};

use super::model::BertModel;
use super::mpnet::MpnetModel;

#[derive(Debug)]
pub(crate) enum Backbone {
    Bert(BertModel),
    Mpnet(MpnetModel),
}

impl Backbone {
    /// # Shapes
    /// - ids: `[batch, seq]`
    /// - pad: `[batch, seq]`, true where the token is padding
    /// - output: `[batch, seq, hidden]`
    pub fn forward(&self, ids: Tensor<2, Int>, pad: Tensor<2, Bool>) -> Tensor<3> {
        match self {
            Self::Bert(m) => m.forward(ids, pad),
            Self::Mpnet(m) => m.forward(ids, pad),
        }
    }

    pub fn load_from(
        &mut self,
        store: &mut SafetensorsStore,
    ) -> Result<ApplyResult, SafetensorsStoreError> {
        match self {
            Self::Bert(m) => m.load_from(store),
            Self::Mpnet(m) => m.load_from(store),
        }
    }
}
