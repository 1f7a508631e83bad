use std::path::PathBuf;

/// The command that puts the model where [`super::SentenceEncoder::load`] looks for it.
pub const FETCH_COMMAND: &str = "cpmem model fetch";
/// The same for MPNet.
pub const FETCH_MPNET_COMMAND: &str = "cpmem model fetch --model mpnet";

#[derive(Debug, thiserror::Error)]
pub enum EncoderError {
    /// The one message for a model directory that is absent, incomplete or unreadable; the
    /// service shows it in its 503 answers, so it says how to fix it.
    #[error(
        "sentence encoder model in {} is missing or unusable ({reason}); run `{fetch}`, which \
         downloads it there",
        dir.display()
    )]
    ModelUnavailable {
        dir: PathBuf,
        reason: String,
        /// The command that fetches this model.
        fetch: &'static str,
    },
    #[error("tokenizing {sentence:?} failed: {reason}")]
    Tokenize { sentence: String, reason: String },
    #[error("reading the encoder output failed: {0}")]
    Output(String),
}

impl EncoderError {
    pub(crate) fn unavailable(dir: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Self {
        Self::ModelUnavailable {
            dir: dir.into(),
            reason: reason.to_string(),
            fetch: FETCH_COMMAND,
        }
    }

    /// The same error naming `command` as the fix.
    pub(crate) fn fetched_by(self, command: &'static str) -> Self {
        match self {
            Self::ModelUnavailable { dir, reason, .. } => Self::ModelUnavailable {
                dir,
                reason,
                fetch: command,
            },
            other => other,
        }
    }
}
