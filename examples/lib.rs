//! Shared helpers of the hrl example programs.
