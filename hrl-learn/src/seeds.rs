//! The random streams of a run: each stream's seed is [`mix`] of the run's seed, the stream's
//! salt and the counters that make it unique (update, environment copy, episode), so every
//! stream is reproducible on its own and a resumed run draws what an uninterrupted one would.

/// Salt of the actor's initial weights.
pub(crate) const ACTOR_INIT: u64 = 0xac70;
/// Salt of the critic's initial weights.
pub(crate) const CRITIC_INIT: u64 = 0xc217;
/// Salt of the episode seeds, mixed with the update, the environment copy and the episode.
pub(crate) const EPISODE: u64 = 0xe915;
/// Salt of an environment copy's action samples in one rollout, mixed with the update and
/// the copy.
pub(crate) const ACTION_SAMPLING: u64 = 0xac7;
/// Salt of an environment copy's held index draws (`index_draw_hold` > 1) in one rollout,
/// mixed with the update and the copy.
pub(crate) const HELD_INDEX_DRAW: u64 = 0x1d7;
/// Salt of the minibatch order of one update, mixed with the update.
pub(crate) const MINIBATCH_ORDER: u64 = 0x5eed;

/// A SplitMix64 hash of a seed and counters: independent, reproducible streams.
pub(crate) fn mix(seed: u64, parts: &[u64]) -> u64 {
    let mut z = seed ^ 0x6a09_e667_f3bc_c909;
    for p in parts {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15 ^ p.wrapping_mul(0xbf58_476d_1ce4_e5b9));
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
    }
    z
}
