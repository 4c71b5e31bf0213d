#pragma once
/// \file
/// parallel_for: runs independent iterations on all cores, with OpenMP when lrft was built
/// with it and std::thread otherwise; the first exception thrown by an iteration is rethrown
/// on the calling thread after every worker has stopped.

#include "lrft/core/types.hpp"

#include <algorithm>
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

/// Calls `body(i, worker)` for every i in [0, n), spread over `threads` workers (0: all
/// hardware threads; 1: in order on the calling thread). `worker` in [0, threads) identifies
/// the calling worker so that bodies can use per-worker scratch. Iterations must be
/// independent. Blocks until all are done.
template <typename Body>
void parallel_for(Index n, Body&& body, int threads = 0) {
  if (n <= 0) return;
  int workers = threads > 0 ? threads : default_thread_count();
  workers = static_cast<int>(std::min<Index>(workers, n));
  if (workers == 1) {
    for (Index i = 0; i < n; ++i) body(i, 0);
    return;
  }
  std::exception_ptr first_error;
  std::mutex error_mutex;
  auto run_range = [&](int worker) {
    const Index begin = n * worker / workers;
    const Index end = n * (worker + 1) / workers;
    try {
      for (Index i = begin; i < end; ++i) body(i, worker);
    } catch (...) {
      const std::lock_guard lock(error_mutex);
      if (!first_error) first_error = std::current_exception();
    }
  };
#if defined(LRFT_HAVE_OPENMP)
#pragma omp parallel for num_threads(workers) schedule(static, 1)
  for (int worker = 0; worker < workers; ++worker) run_range(worker);
#else
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(workers - 1));
  for (int worker = 1; worker < workers; ++worker) pool.emplace_back(run_range, worker);
  run_range(0);
  for (auto& thread : pool) thread.join();
#endif
  if (first_error) std::rethrow_exception(first_error);
}

}  // namespace lrft::core
