//! The seam between the learner and the processes that train it together: a
//! [`Communicator`] says which rank this process is among how many, and sums, takes the
//! maximum of, or broadcasts small slices across them. [`SingleProcess`] (the default) is one
//! rank that does nothing; with the `mpi` feature, `MpiCommunicator` runs the same learner as
//! one rank of an MPI job (data-parallel MAPPO: docs/learning.md, "Training on MPI").
//!
//! What the learner does with it, as one layer around the same training loop:
//! - rank `r` steps its contiguous share [`env_shard`] of the `n_envs` copies, with the
//!   copies' own seeds, so the episodes are those of one process;
//! - the value normaliser and advantage normalisation sum their statistics over all ranks;
//! - every minibatch is drawn from the global batch by the same seeded permutation on every
//!   rank; each rank computes the loss of the samples it holds divided by the minibatch's
//!   global count of active samples, so the sum of the ranks' gradients is the gradient of the
//!   global minibatch's mean loss; it is summed over ranks before the one Adam step every rank
//!   takes, and all ranks hold the same parameters (checked after every update);
//! - rank 0 alone writes curves, checkpoints and plots and feeds the observer.

use std::ops::Range;

use crate::LearnError;

/// The processes that train one learner together. Every method but [`rank`](Self::rank) and
/// [`size`](Self::size) is collective: every rank calls it, in the same order, with slices
/// of the same length.
///
/// A rank whose training fails must not simply return while the others wait in a collective
/// call: [`abort`](Self::abort) ends every rank of the job.
pub trait Communicator: Send + std::fmt::Debug {
    /// This process's rank, `0..size`.
    fn rank(&self) -> usize;
    /// How many ranks train together.
    fn size(&self) -> usize;
    /// Replaces `values` by their element-wise sum over all ranks.
    fn all_reduce_sum_f32(&self, values: &mut [f32]);
    /// Replaces `values` by their element-wise sum over all ranks.
    fn all_reduce_sum_f64(&self, values: &mut [f64]);
    /// Replaces `values` by their element-wise maximum over all ranks.
    fn all_reduce_max_f64(&self, values: &mut [f64]);
    /// Replaces `values` on every rank by rank 0's.
    fn broadcast_f64(&self, values: &mut [f64]);
    /// Returns when every rank has called it.
    fn barrier(&self);
    /// Ends every rank of the job with exit status `code` (a failed rank calls it after
    /// reporting its error, so that the others do not wait for it forever).
    fn abort(&self, code: i32) -> !;
}

/// One process alone: rank 0 of 1; every reduction and broadcast leaves the values as they
/// are.
#[derive(Debug, Default, Clone, Copy)]
pub struct SingleProcess;

impl Communicator for SingleProcess {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn all_reduce_sum_f32(&self, _values: &mut [f32]) {}
    fn all_reduce_sum_f64(&self, _values: &mut [f64]) {}
    fn all_reduce_max_f64(&self, _values: &mut [f64]) {}
    fn broadcast_f64(&self, _values: &mut [f64]) {}
    fn barrier(&self) {}
    fn abort(&self, code: i32) -> ! {
        std::process::exit(code)
    }
}

/// The environment copies rank `rank` of `size` steps: a contiguous share of `0..n_envs`,
/// the first `n_envs % size` ranks one copy more than the others.
///
/// # Errors
/// More ranks than copies (every rank needs at least one), or no rank.
pub fn env_shard(n_envs: usize, rank: usize, size: usize) -> Result<Range<usize>, LearnError> {
    if size == 0 || rank >= size {
        return Err(LearnError::Distributed(format!(
            "rank {rank} of {size} ranks: expected a rank below a size of at least 1"
        )));
    }
    if size > n_envs {
        return Err(LearnError::Distributed(format!(
            "{size} ranks for {n_envs} environment copies (n_envs): every rank needs at least \
             one copy, so start at most {n_envs} ranks or raise n_envs"
        )));
    }
    let (base, extra) = (n_envs / size, n_envs % size);
    let start = rank * base + rank.min(extra);
    Ok(start..start + base + usize::from(rank < extra))
}

/// How many copies each rank of `size` steps, as the CLI reports it (e.g. "4, 4").
pub fn copies_per_rank(n_envs: usize, size: usize) -> Result<Vec<usize>, LearnError> {
    (0..size)
        .map(|r| env_shard(n_envs, r, size).map(|s| s.len()))
        .collect()
}

/// How many ranks hold other `values` than rank 0, and rank 0's values. Collective.
pub(crate) fn differ_from_root(comm: &dyn Communicator, values: [f64; 2]) -> (usize, [f64; 2]) {
    let mut root = values;
    comm.broadcast_f64(&mut root);
    let mut differing = [f64::from(u8::from(values != root))];
    comm.all_reduce_sum_f64(&mut differing);
    (differing[0] as usize, root)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_are_contiguous_cover_every_copy_and_differ_by_at_most_one() {
        for n_envs in 1..20 {
            for size in 1..=n_envs {
                let shards: Vec<_> = (0..size)
                    .map(|r| env_shard(n_envs, r, size).unwrap())
                    .collect();
                assert_eq!(shards[0].start, 0);
                assert_eq!(shards[size - 1].end, n_envs);
                for pair in shards.windows(2) {
                    assert_eq!(pair[0].end, pair[1].start);
                }
                let (min, max) = shards.iter().fold((usize::MAX, 0), |(lo, hi), s| {
                    (lo.min(s.len()), hi.max(s.len()))
                });
                assert!(
                    min >= 1 && max - min <= 1,
                    "{n_envs} over {size}: {shards:?}"
                );
            }
        }
        assert_eq!(env_shard(8, 1, 2).unwrap(), 4..8);
        assert_eq!(copies_per_rank(10, 3).unwrap(), [4, 3, 3]);
    }

    #[test]
    fn more_ranks_than_copies_is_a_clear_error() {
        let err = env_shard(2, 0, 3).unwrap_err().to_string();
        assert!(err.contains("3 ranks for 2 environment copies"), "{err}");
        assert!(env_shard(4, 4, 4).is_err());
        assert!(env_shard(4, 0, 0).is_err());
    }
}
