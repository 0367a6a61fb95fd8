//! The process's allocator, set up for libtorch's large, short-lived tensors.

use std::sync::Once;

/// Makes glibc's `malloc` keep the memory the process frees for reuse, instead of handing
/// large blocks back to the operating system (`M_MMAP_MAX = 0`: no block gets its own
/// mapping; `M_TRIM_THRESHOLD` at its maximum: the heap is not shrunk).
///
/// A PPO update allocates and frees tensors of tens of megabytes per minibatch (the paper
/// preset's activations: 40,000 rows × 512 floats, 82 MB each). glibc maps each block above
/// its threshold (at most 32 MB) on its own and unmaps it when freed, so every minibatch
/// faults those pages in again and the kernel zeroes them: on the 2-core VM a fifth of an
/// epoch's time (`ppo/paper_epoch` 9.7 s → 6.2 s with this, docs/learning.md). The price is
/// that the process's resident memory stays at its peak. Results do not change: libtorch
/// aligns every tensor itself.
///
/// [`Mappo::new`](crate::Mappo::new) (and so [`Mappo::resume`](crate::Mappo::resume)) calls
/// this once per process; it does nothing after the first call, or where the C library is not
/// glibc. The same settings from outside the process:
/// `GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647`.
pub fn retain_freed_memory() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: `mallopt` only changes allocator parameters; glibc documents both options
        // as safe to set at any time, with blocks already mapped freed as before.
        #[allow(unsafe_code)]
        unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0);
            libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        }
    });
}
