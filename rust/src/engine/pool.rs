//! Thread pools, one per thread count, owned by this process. A child forked after a
//! parallel call inherits the pools' memory but not their threads; handing it those
//! pools would deadlock, so each pool remembers the process that built it and a child
//! builds its own (tokenizers' lesson).

use std::sync::{Arc, Mutex};

use rayon::{ThreadPool, ThreadPoolBuilder};

use crate::error::{invalid, Error};

struct Pools {
    pid: u32,
    by_threads: Vec<(usize, Arc<ThreadPool>)>,
}

static POOLS: Mutex<Option<Pools>> = Mutex::new(None);

/// The thread count used when the caller gives none: `KEPLERFAST_NUM_THREADS`, else
/// `RAYON_NUM_THREADS`, else every core.
pub fn default_threads() -> usize {
    ["KEPLERFAST_NUM_THREADS", "RAYON_NUM_THREADS"]
        .iter()
        .filter_map(|v| std::env::var(v).ok()?.trim().parse::<usize>().ok())
        .find(|&t| t > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// The most threads a pool gets: four per core, and at least 64.
pub fn max_threads() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    cores.saturating_mul(4).max(64)
}

pub fn pool(threads: Option<usize>) -> Result<Arc<ThreadPool>, Error> {
    let threads = threads.unwrap_or_else(default_threads);
    if threads == 0 {
        return Err(invalid("threads: must be a positive integer or None"));
    }
    // Results never depend on the thread count: an absurd request (10⁵ threads would
    // exhaust the machine) runs on at most `max_threads()`.
    let threads = threads.min(max_threads());
    let pid = std::process::id();
    let mut guard = POOLS
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if guard.as_ref().is_some_and(|p| p.pid != pid) {
        // Inherited through fork: the worker threads are gone; never touch these pools.
        std::mem::forget(guard.take());
    }
    let pools = guard.get_or_insert_with(|| Pools {
        pid,
        by_threads: Vec::new(),
    });
    if let Some((_, p)) = pools.by_threads.iter().find(|(t, _)| *t == threads) {
        return Ok(p.clone());
    }
    let p = Arc::new(
        ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("keplerfast-{i}"))
            .build()
            .map_err(|e| invalid(format!("threads: cannot start {threads} threads: {e}")))?,
    );
    pools.by_threads.push((threads, p.clone()));
    Ok(p)
}
