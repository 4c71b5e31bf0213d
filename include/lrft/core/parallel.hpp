#pragma once
/// \file
/// parallel_for: runs independent iterations on all cores, with OpenMP when lrft was built
/// with it and std::thread otherwise; the first exception thrown by an iteration is rethrown
/// on the calling thread after every worker has stopped.
///
/// Workers take iterations in small chunks from a shared counter instead of one fixed share
/// each, so that on a busy machine a worker the scheduler keeps waiting does not hold up the
/// others: they take its work. Which worker runs which iteration therefore varies from run to
/// run; `worker` is for per-worker scratch, and results must depend only on the index.
///
/// Threads cost time to start (tens of microseconds on a virtual machine), which a small batch
/// does not repay: two threads once made a 128 x 8 reward batch slower than one. So the calling
/// thread starts alone, and measures: it runs iterations (1, 2, 4, ... at a time) until it has
/// spent about what starting the other workers costs (thread_start_seconds, measured once per
/// process); if work is left and the time it would save on the workers (the measured time per
/// iteration times what is left) is more than twice their start, they start and share the
/// rest; otherwise the calling thread finishes alone. The choice follows the work of this call
/// on this machine, not a constant.

#include "lrft/core/types.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#if defined(LRFT_HAVE_OPENMP)
#include <omp.h>
#endif

namespace lrft::core {

/// The number of worker threads parallel_for uses when asked for 0: every hardware thread.
[[nodiscard]] inline int default_thread_count() noexcept {
#if defined(LRFT_HAVE_OPENMP)
  return std::max(1, omp_get_max_threads());
#else
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
#endif
}

namespace detail {

/// The wall time to start and join one thread on this machine: the fastest of a few, measured
/// on first use.
[[nodiscard]] inline double thread_start_seconds() {
  static const double seconds = [] {
    double best = 1.0;
    for (int i = 0; i < 4; ++i) {
      const auto start = std::chrono::steady_clock::now();
      std::thread([] {}).join();
      best = std::min(
          best, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    }
    return best;
  }();
  return seconds;
}

}  // namespace detail

/// Calls `body(i, worker)` for every i in [0, n), spread over `threads` workers (0: all
/// hardware threads; 1: in order on the calling thread). `worker` in [0, threads) identifies
/// the calling worker, and no two threads run with the same `worker` at once, so that bodies
/// can use per-worker scratch. Iterations must be independent. Blocks until all are done;
/// after an exception the remaining chunks are skipped. A call whose work would not repay
/// starting the workers runs on the calling thread alone (see the file comment).
template <typename Body>
void parallel_for(Index n, Body&& body, int threads = 0) {
  if (n <= 0) return;
  int workers = threads > 0 ? threads : default_thread_count();
  workers = static_cast<int>(std::min<Index>(workers, n));
  if (workers == 1) {
    for (Index i = 0; i < n; ++i) body(i, 0);
    return;
  }
  // The calling thread alone first, for about the time the other workers take to start.
  const double start_cost = detail::thread_start_seconds() * (workers - 1);
  const auto began = std::chrono::steady_clock::now();
  Index done = 0;
  for (Index step = 1; done < n; step *= 2) {
    const Index end = std::min(n, done + step);
    for (; done < end; ++done) body(done, 0);
    const double spent =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count();
    if (spent >= start_cost) {
      const double saved =
          spent / static_cast<double>(done) * static_cast<double>(n - done) * (1.0 - 1.0 / workers);
      if (saved <= 2.0 * start_cost) {
        for (; done < n; ++done) body(done, 0);
      }
      break;
    }
  }
  if (done == n) return;
  // About eight chunks per worker of what is left: few enough that the counter costs nothing,
  // enough that a stalled worker's share is small.
  const Index chunk = std::max<Index>(1, (n - done) / (8 * static_cast<Index>(workers)));
  std::atomic<Index> next{done};
  std::atomic<bool> failed{false};
  std::exception_ptr first_error;
  std::mutex error_mutex;
  auto run = [&](int worker) {
    try {
      for (Index begin = next.fetch_add(chunk, std::memory_order_relaxed);
           begin < n && !failed.load(std::memory_order_relaxed);
           begin = next.fetch_add(chunk, std::memory_order_relaxed)) {
        const Index end = std::min(n, begin + chunk);
        for (Index i = begin; i < end; ++i) body(i, worker);
      }
    } catch (...) {
      const std::lock_guard lock(error_mutex);
      if (!first_error) first_error = std::current_exception();
      failed.store(true, std::memory_order_relaxed);
    }
  };
#if defined(LRFT_HAVE_OPENMP)
#pragma omp parallel num_threads(workers)
  run(omp_get_thread_num());
#else
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(workers - 1));
  for (int worker = 1; worker < workers; ++worker) pool.emplace_back(run, worker);
  run(0);
  for (auto& thread : pool) thread.join();
#endif
  if (first_error) std::rethrow_exception(first_error);
}

}  // namespace lrft::core
