//! Reading a sentence-transformers model directory: configs, tokenizer and safetensors weights.
//! Local files only; `fetch` is what downloads them.

use std::fs;
use std::path::Path;

use serde::Deserialize;

use super::error::EncoderError;
use super::fast::FastEncoder;
use super::model::BertConfig;
use super::mpnet::MpnetConfig;
use super::tokenize::SentenceTokenizer;
use super::weights::SafetensorsFile;

pub(crate) const CONFIG: &str = "config.json";
pub(crate) const WEIGHTS: &str = "model.safetensors";
pub(crate) const TOKENIZER: &str = "tokenizer.json";
const SENTENCE_CONFIG: &str = "sentence_bert_config.json";
const MODULES: &str = "modules.json";
const POOLING: &str = "1_Pooling/config.json";

/// Everything `SentenceEncoder` is made of.
pub(crate) struct LoadedModel {
    pub model: FastEncoder,
    pub dim: usize,
    pub tokenizer: SentenceTokenizer,
}

/// The architecture a `config.json` describes.
enum Architecture {
    Bert(BertConfig),
    Mpnet(MpnetConfig),
}

/// Which architecture a `config.json` describes; BERT when it does not say.
#[derive(Deserialize)]
struct ModelType {
    #[serde(default)]
    model_type: Option<String>,
}

#[derive(Deserialize)]
struct SentenceConfig {
    max_seq_length: usize,
}

#[derive(Deserialize)]
struct ModuleEntry {
    #[serde(rename = "type")]
    kind: String,
}

#[derive(Deserialize)]
struct PoolingConfig {
    #[serde(default)]
    pooling_mode_mean_tokens: bool,
    #[serde(default)]
    pooling_mode_cls_token: bool,
    #[serde(default)]
    pooling_mode_max_tokens: bool,
    #[serde(default)]
    pooling_mode_mean_sqrt_len_tokens: bool,
}

fn read_json<T: for<'de> Deserialize<'de>>(dir: &Path, name: &str) -> Result<T, EncoderError> {
    parse_json(dir, name, &read_text(dir, name)?)
}

fn read_text(dir: &Path, name: &str) -> Result<String, EncoderError> {
    fs::read_to_string(dir.join(name))
        .map_err(|e| EncoderError::unavailable(dir, format!("{name}: {e}")))
}

/// `text`, the contents of `name` in `dir`, as a `T`.
fn parse_json<T: for<'de> Deserialize<'de>>(
    dir: &Path,
    name: &str,
    text: &str,
) -> Result<T, EncoderError> {
    serde_json::from_str(text).map_err(|e| EncoderError::unavailable(dir, format!("{name}: {e}")))
}

/// The pipeline this code implements is Transformer → mean pooling → Normalize; a model dir
/// that asks for anything else is refused instead of being embedded differently.
fn check_pipeline(dir: &Path) -> Result<(), EncoderError> {
    if dir.join(MODULES).exists() {
        let modules: Vec<ModuleEntry> = read_json(dir, MODULES)?;
        let normalizes = modules.iter().any(|m| m.kind.ends_with(".Normalize"));
        let unknown = modules.iter().find(|m| {
            !(m.kind.ends_with(".Transformer")
                || m.kind.ends_with(".Pooling")
                || m.kind.ends_with(".Normalize"))
        });
        if let Some(m) = unknown {
            return Err(EncoderError::unavailable(
                dir,
                format!("unsupported module {}", m.kind),
            ));
        }
        if !normalizes {
            return Err(EncoderError::unavailable(
                dir,
                "modules.json has no Normalize step",
            ));
        }
    }
    if dir.join(POOLING).exists() {
        let p: PoolingConfig = read_json(dir, POOLING)?;
        if !p.pooling_mode_mean_tokens
            || p.pooling_mode_cls_token
            || p.pooling_mode_max_tokens
            || p.pooling_mode_mean_sqrt_len_tokens
        {
            return Err(EncoderError::unavailable(
                dir,
                "pooling is not plain mean pooling",
            ));
        }
    }
    Ok(())
}

/// Whether `dir` holds the files a model is loaded from, without reading them.
pub(crate) fn check_files(dir: &Path) -> Result<(), EncoderError> {
    if !dir.is_dir() {
        return Err(EncoderError::unavailable(dir, "no such directory"));
    }
    for name in [CONFIG, WEIGHTS, TOKENIZER] {
        if !dir.join(name).is_file() {
            return Err(EncoderError::unavailable(dir, format!("{name} is missing")));
        }
    }
    Ok(())
}

pub(crate) fn load(dir: &Path) -> Result<LoadedModel, EncoderError> {
    check_files(dir)?;
    let invalid = |e: String| EncoderError::unavailable(dir, format!("{CONFIG}: {e}"));
    let config = read_text(dir, CONFIG)?;
    let model_type: ModelType = parse_json(dir, CONFIG, &config)?;
    let architecture = match model_type.model_type.as_deref() {
        Some("mpnet") => Architecture::Mpnet(parse_json(dir, CONFIG, &config)?),
        Some("bert") | None => Architecture::Bert(parse_json(dir, CONFIG, &config)?),
        Some(other) => {
            return Err(invalid(format!(
                "model_type {other:?} is not supported (\"bert\" or \"mpnet\")"
            )));
        }
    };
    // (hidden size, longest input the position table allows)
    let (dim, max_positions) = match &architecture {
        Architecture::Bert(config) => {
            config.validate().map_err(invalid)?;
            (config.hidden_size, config.max_position_embeddings)
        }
        Architecture::Mpnet(config) => {
            config.validate().map_err(invalid)?;
            (config.hidden_size, config.max_tokens())
        }
    };
    check_pipeline(dir)?;

    // sentence-transformers truncates at max_seq_length (256 for MiniLM, 384 for MPNet), not
    // at the 128 that the packaged tokenizer.json carries; never beyond the position table.
    let max_len = if dir.join(SENTENCE_CONFIG).exists() {
        read_json::<SentenceConfig>(dir, SENTENCE_CONFIG)?.max_seq_length
    } else {
        max_positions
    }
    .min(max_positions);
    let tokenizer = SentenceTokenizer::from_file(&dir.join(TOKENIZER), max_len)
        .map_err(|e| EncoderError::unavailable(dir, format!("{TOKENIZER}: {e}")))?;

    let weights = |e: String| EncoderError::unavailable(dir, format!("{WEIGHTS}: {e}"));
    let tensors = SafetensorsFile::open(&dir.join(WEIGHTS)).map_err(weights)?;
    // Tensors the pass does not use (`embeddings.position_ids`, the pooler) are left alone;
    // every one it needs must be there, of the shape config.json gives it.
    let model = match &architecture {
        Architecture::Bert(config) => FastEncoder::bert(&tensors, config),
        Architecture::Mpnet(config) => FastEncoder::mpnet(&tensors, config),
    }
    .map_err(weights)?;
    Ok(LoadedModel {
        model,
        dim,
        tokenizer,
    })
}

/// burn's own way in: a burn module filled through burn's store from a `model.safetensors`.
/// [`super::fast`]'s tests hold the packed pass, and the names and layouts this loader reads,
/// to it.
#[cfg(test)]
pub(crate) mod reference {
    use burn::store::{KeyRemapper, ModuleSnapshot, PyTorchToBurnAdapter, SafetensorsStore};
    use burn::tensor::Device;

    use super::super::model::{BertConfig, BertModel};
    use super::super::mpnet::{MpnetConfig, MpnetModel};

    /// Hugging Face BERT names → burn `TransformerEncoder` names, applied in this order. The
    /// adapter then transposes Linear weights and renames LayerNorm weight/bias to gamma/beta.
    const KEY_REMAPS: [(&str, &str); 9] = [
        (r"^bert\.", ""),
        (r"^encoder\.layer\.(\d+)\.", "encoder.layers.$1."),
        (r"\.attention\.self\.(query|key|value)\.", ".mha.$1."),
        (r"\.attention\.output\.dense\.", ".mha.output."),
        (r"\.attention\.output\.LayerNorm\.", ".norm_1."),
        (r"\.intermediate\.dense\.", ".pwff.linear_inner."),
        (r"(layers\.\d+)\.output\.dense\.", "$1.pwff.linear_outer."),
        (r"(layers\.\d+)\.output\.LayerNorm\.", "$1.norm_2."),
        (r"^embeddings\.LayerNorm\.", "embeddings.layer_norm."),
    ];

    /// Hugging Face MPNet names → [`super::super::mpnet`]'s, which mirror them but for this one.
    const MPNET_KEY_REMAPS: [(&str, &str); 1] = [(r"\.LayerNorm\.", ".layer_norm.")];

    /// Every parameter of `model` from `file`; none may be left at its random init.
    fn fill(model: &mut impl ModuleSnapshot, file: Vec<u8>, remaps: &[(&str, &str)]) {
        let remapper = KeyRemapper::from_patterns(remaps.to_vec()).unwrap();
        let mut store = SafetensorsStore::from_bytes(Some(file))
            .with_from_adapter(PyTorchToBurnAdapter)
            .remap(remapper)
            .allow_partial(true);
        let result = model.load_from(&mut store).unwrap();
        assert!(result.errors.is_empty(), "{:?}", result.errors);
        assert!(
            result.missing.is_empty(),
            "not in the file: {:?}",
            result.missing
        );
    }

    pub fn bert(file: Vec<u8>, config: &BertConfig, device: &Device) -> BertModel {
        let mut model = config.init(device);
        fill(&mut model, file, &KEY_REMAPS);
        model
    }

    pub fn mpnet(file: Vec<u8>, config: &MpnetConfig, device: &Device) -> MpnetModel {
        let mut model = config.init(device);
        fill(&mut model, file, &MPNET_KEY_REMAPS);
        model
    }
}
