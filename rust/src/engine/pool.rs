//! Thread pools, one per thread count, owned by this process. A child forked after a
//! parallel call inherits the pools' memory but not their threads; handing it those
//! pools would deadlock, so each pool remembers the process that built it and a child
//! builds its own (tokenizers' lesson).

use std::sync::{Arc, Mutex, PoisonError};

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

/// The thread count a call runs on: `threads`, else the default, at most `max_threads()`.
fn resolve(threads: Option<usize>) -> Result<usize, Error> {
    let threads = threads.unwrap_or_else(default_threads);
    if threads == 0 {
        return Err(invalid("threads: must be a positive integer or None"));
    }
    // Results never depend on the thread count: an absurd request (10⁵ threads would
    // exhaust the machine) runs on at most `max_threads()`.
    Ok(threads.min(max_threads()))
}

/// Runs `work` on every item of `items` on `threads` threads, the calling thread one of
/// them. The caller starts on the first item at once while the others wake, and each
/// item goes to the first thread free, so the threads end within one item of each
/// other. Against a parallel iterator installed on the pool (the caller asleep, a worker
/// woken to split the work and wake the next, the caller woken at the end) that is one
/// wake-up instead of three on the way of every call; one thread runs with no pool.
pub fn for_each_shared<I, F>(threads: Option<usize>, items: I, work: F) -> Result<(), Error>
where
    I: Iterator + Send,
    I::Item: Send,
    F: Fn(I::Item) + Sync,
{
    let threads = resolve(threads)?;
    let queue = Mutex::new(items);
    // The lock is held while an item is taken, never while it is worked on.
    let next = || queue.lock().unwrap_or_else(PoisonError::into_inner).next();
    let drain = || {
        while let Some(item) = next() {
            work(item);
        }
    };
    if threads == 1 {
        drain();
        return Ok(());
    }
    pool(Some(threads))?.in_place_scope(|scope| {
        for _ in 1..threads {
            scope.spawn(|_| drain());
        }
        drain();
    });
    Ok(())
}

pub fn pool(threads: Option<usize>) -> Result<Arc<ThreadPool>, Error> {
    let threads = resolve(threads)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn for_each_shared_works_each_item_once_whatever_the_thread_count() {
        for threads in [1, 2, 3, 8] {
            let mut seen = vec![0u32; 1000];
            for_each_shared(Some(threads), seen.iter_mut().enumerate(), |(i, s)| {
                *s += 1 + u32::try_from(i).unwrap();
            })
            .unwrap();
            assert!(seen.iter().enumerate().all(|(i, &s)| s == 1 + i as u32));
        }
        assert!(for_each_shared(Some(0), 0..1, |_| {}).is_err());
    }
}
