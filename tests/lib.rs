//! Cross-crate integration tests of hrl live in this package's test targets.
