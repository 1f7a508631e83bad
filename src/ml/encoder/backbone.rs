//! The transformer under the pooling: BERT (MiniLM) or MPNet, chosen by `config.json`.

use burn::store::{ApplyResult, ModuleSnapshot, SafetensorsStore, SafetensorsStoreError};

use super::model::{BertConfig, BertModel};
use super::mpnet::{MpnetConfig, MpnetModel};

#[derive(Debug)]
pub(crate) enum Backbone {
    /// The config goes along: the packed pass ([`super::fast`]) reads its sizes.
    Bert {
        model: BertModel,
        config: BertConfig,
    },
    Mpnet {
        model: MpnetModel,
        config: MpnetConfig,
    },
}

impl Backbone {
    pub fn load_from(
        &mut self,
        store: &mut SafetensorsStore,
    ) -> Result<ApplyResult, SafetensorsStoreError> {
        match self {
            Self::Bert { model, .. } => model.load_from(store),
            Self::Mpnet { model, .. } => model.load_from(store),
        }
    }
}
