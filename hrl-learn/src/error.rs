//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong while building, training, saving or loading a learner.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LearnError {
    /// A setting that cannot run: which one, what it was and what was expected.
    #[error("invalid learner settings: {0}")]
    InvalidConfig(String),
    /// The environment does not fit the learner (e.g. a checkpoint made for another one).
    #[error("environment mismatch: {0}")]
    EnvMismatch(String),
    /// The environment rejected an action or failed.
    #[error(transparent)]
    Env(#[from] hrl_core::CoreError),
    /// libtorch reported an error.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A checkpoint that is missing, corrupt, or made for something else.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The checkpoint directory or file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The ranks of a distributed run disagree or cannot run together (e.g. more ranks than
    /// environment copies, ranks resumed from different checkpoints, or parameters that
    /// diverged), described.
    #[error("distributed training: {0}")]
    Distributed(String),
    /// A plot could not be drawn.
    #[error("plot {path}: {reason}")]
    Plot {
        /// The output file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

impl LearnError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn checkpoint(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::Checkpoint {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
