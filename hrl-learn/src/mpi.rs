//! The [`Communicator`] of an MPI job (feature `mpi`): rsmpi over the system's MPI library
//! (Debian: `libopenmpi-dev`, `openmpi-bin`), on `MPI_COMM_WORLD`.

use std::sync::Arc;

use mpi::Threading;
use mpi::collective::SystemOperation;
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::{Communicator as _, CommunicatorCollectives as _, Root as _};

use crate::{Communicator, LearnError};

/// This process as one rank of the MPI job it was started in (`mpirun -np R …`; started
/// alone, a job of one). MPI is finalised when the last clone is dropped. Every MPI call is
/// made on the thread that called [`init`](Self::init) (MPI's "funneled" threading: the
/// learner calls it from its update, never from the rollout's workers).
#[derive(Clone)]
pub struct MpiCommunicator {
    // Held for its `Drop` (MPI_Finalize); the world communicator is made anew for each call,
    // which keeps this type `Send` (a communicator handle is a raw pointer).
    _universe: Arc<Universe>,
    rank: usize,
    size: usize,
}

impl std::fmt::Debug for MpiCommunicator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpiCommunicator")
            .field("rank", &self.rank)
            .field("size", &self.size)
            .finish_non_exhaustive()
    }
}

impl MpiCommunicator {
    /// Initialises MPI (once per process).
    ///
    /// # Errors
    /// MPI was initialised already, or the library cannot call MPI from one thread while
    /// others run (`MPI_THREAD_FUNNELED`).
    pub fn init() -> Result<Self, LearnError> {
        let (universe, threading) = mpi::initialize_with_threading(Threading::Funneled)
            .ok_or_else(|| {
                LearnError::Distributed("MPI is initialised already in this process".into())
            })?;
        if threading < Threading::Funneled {
            return Err(LearnError::Distributed(format!(
                "the MPI library provides threading level {threading:?}, and training needs \
                 Funneled (libtorch and rayon run threads beside the MPI calls)"
            )));
        }
        let world = universe.world();
        let (rank, size) = (world.rank(), world.size());
        let index = |v: i32| usize::try_from(v).unwrap_or(0);
        Ok(Self {
            _universe: Arc::new(universe),
            rank: index(rank),
            size: index(size),
        })
    }

    /// How many ranks of the job run on this host (those that share its memory), counting
    /// this one. Collective.
    pub fn ranks_on_this_host(&self) -> usize {
        let host = world().split_shared(0);
        usize::try_from(host.size()).unwrap_or(1).max(1)
    }

    /// Shares this host's cores among the job's ranks on it: unless `RAYON_NUM_THREADS` is
    /// set or the rank is alone on its host, each rank's rollout workers (rayon) and
    /// libtorch's intra-op threads (where the settings leave them at libtorch's default) get
    /// the host's cores divided by its ranks (at least one). Returns the thread count, or `None` where the defaults stay.
    /// Collective; call it before anything runs on rayon's pool.
    ///
    /// # Errors
    /// rayon's global pool was built already.
    pub fn share_host_cores(&self) -> Result<Option<usize>, LearnError> {
        let ranks_here = self.ranks_on_this_host();
        // One rank on the host keeps the defaults of one process (and its results: setting
        // libtorch's thread count also fixes MKL's settings of the calling thread).
        if ranks_here == 1 || std::env::var_os("RAYON_NUM_THREADS").is_some() {
            return Ok(None);
        }
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        let threads = (cores / ranks_here).max(1);
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .map_err(|e| LearnError::Distributed(format!("cannot size rayon's pool: {e}")))?;
        tch::set_num_threads(i32::try_from(threads).unwrap_or(1));
        Ok(Some(threads))
    }

    /// This host's name, as MPI knows it.
    pub fn host_name(&self) -> String {
        mpi::environment::processor_name().unwrap_or_else(|_| "?".into())
    }
}

fn world() -> SimpleCommunicator {
    SimpleCommunicator::world()
}

impl Communicator for MpiCommunicator {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_reduce_sum_f32(&self, values: &mut [f32]) {
        let send = values.to_vec();
        world().all_reduce_into(&send[..], values, SystemOperation::sum());
    }

    fn all_reduce_sum_f64(&self, values: &mut [f64]) {
        let send = values.to_vec();
        world().all_reduce_into(&send[..], values, SystemOperation::sum());
    }

    fn all_reduce_max_f64(&self, values: &mut [f64]) {
        let send = values.to_vec();
        world().all_reduce_into(&send[..], values, SystemOperation::max());
    }

    fn broadcast_f64(&self, values: &mut [f64]) {
        world().process_at_rank(0).broadcast_into(values);
    }

    fn barrier(&self) {
        world().barrier();
    }

    fn abort(&self, code: i32) -> ! {
        world().abort(code)
    }
}
