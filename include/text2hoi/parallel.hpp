// text2hoi/parallel.hpp — the small persistent thread pool the stages share.
//
//   t2h::ThreadPool pool(4);                 // the calling thread + 3 workers
//   {
//     t2h::ParallelScope use(pool);          // stages called on this thread use the pool
//     denoiser.denoise(...);                 // its GEMMs and attention heads run on 4 threads
//   }
//   options.threads = 4;                     // or: Model::generate makes a pool of its own
//   options.pool = &pool;                    //     or uses yours (kept across generations)
//
// Results do not depend on the number of threads: work is cut into pieces by the sizes
// of the problem alone (never by the thread count) and each piece is computed the same
// way wherever it runs, so 1, 2 or 16 threads give the same bits.
//
// A pool serves one parallel_for at a time. A second thread that calls it while it is
// busy, or a task that calls it again from inside, runs its pieces itself, in order —
// the same result, no deadlock. The calling thread takes pieces too and never waits for
// a worker that has not started (on a machine busy with other work it simply does more
// of them). Workers spin for a short while after a job (the stages issue many small ones
// back to back) and then sleep on a condition variable.
//
// T2H_NO_THREADS (defined by the build, or implied by WebAssembly without pthreads):
// ThreadPool starts no worker and every parallel_for runs on the calling thread.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#if defined(__EMSCRIPTEN__) && !defined(__EMSCRIPTEN_PTHREADS__) && !defined(T2H_NO_THREADS)
#define T2H_NO_THREADS
#endif

namespace t2h {

class ThreadPool {
 public:
  // `threads` counts the calling thread: 1 (or less) starts no worker. 0 = one per CPU.
  explicit ThreadPool(int threads = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int threads() const { return static_cast<int>(workers_.size()) + 1; }

  // Calls task(i) for every i in [0, count), on the workers and the calling thread, and
  // returns when all are done. An exception thrown by a task is rethrown here (the first
  // one; the other pieces still run).
  template <class Task>
  void parallel_for(int64_t count, Task&& task) {
    parallel_for_slots(count, [&task](int64_t i, int) { task(i); });
  }

  // The same with task(i, slot), where slot (0 … threads()−1) names the thread that runs
  // piece i: pieces running at the same time have different slots, so scratch space
  // indexed by slot, made ready before the call, needs no lock. Pieces run in order on
  // the calling thread (busy or nested) all have slot 0.
  template <class Task>
  void parallel_for_slots(int64_t count, Task&& task) {
    using Plain = std::remove_reference_t<Task>;
    auto call = [](void* context, int64_t i, int slot) { (*static_cast<Plain*>(context))(i, slot); };
    run(count, call, const_cast<void*>(static_cast<const void*>(&task)));
  }

  static int hardware_threads() {
#ifdef T2H_NO_THREADS
    return 1;
#else
    const unsigned n = std::thread::hardware_concurrency();
    return n == 0 ? 1 : static_cast<int>(n);
#endif
  }

 private:
  using Call = void (*)(void*, int64_t, int);
  void run(int64_t count, Call call, void* context);
  void work_on(uint32_t epoch, int slot);  // takes and runs pieces of job `epoch` while there are any
  void worker_loop(int slot);

  std::vector<std::thread> workers_;
  std::atomic<bool> busy_{false};
  // The job. claim_ holds (epoch << 32 | next piece): a caller publishes a job by storing
  // a new epoch with piece 0 (release) after its fields; a thread takes piece i with a
  // compare-exchange that also checks the epoch, so a worker that slept through a job
  // can never take a piece of the next one. The fields of consecutive jobs live in two
  // slots (epoch & 1): while a caller fills the next job's slot, a late worker still
  // checks its own job's count, never the new one.
  struct Job {
    std::atomic<Call> call{nullptr};
    std::atomic<void*> context{nullptr};
    std::atomic<int64_t> count{0};
  } jobs_[2];
  std::atomic<uint64_t> claim_{0};
  std::atomic<int64_t> done_{0};  // pieces finished in the current job
  std::exception_ptr error_;
  std::mutex error_mutex_;
  // Sleeping workers wait here; stop_ ends them.
  std::mutex sleep_mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
};

namespace detail {
inline ThreadPool*& current_pool() {
  thread_local ThreadPool* pool = nullptr;
  return pool;
}

// task(i) for i in [0, count) on the pool of this thread's ParallelScope, or in order
// here when there is none.
template <class Task>
void parallel_for(int64_t count, Task&& task) {
  if (ThreadPool* pool = current_pool(); pool && count > 1 && pool->threads() > 1)
    pool->parallel_for(count, task);
  else
    for (int64_t i = 0; i < count; ++i) task(i);
}

// The threads a parallel_for_slots here may run on: its slots are 0 … this − 1.
inline int parallel_slots() {
  const ThreadPool* pool = current_pool();
  return pool ? pool->threads() : 1;
}

// task(i, slot) the same way (ThreadPool::parallel_for_slots; in order here: slot 0).
template <class Task>
void parallel_for_slots(int64_t count, Task&& task) {
  if (ThreadPool* pool = current_pool(); pool && count > 1 && pool->threads() > 1)
    pool->parallel_for_slots(count, task);
  else
    for (int64_t i = 0; i < count; ++i) task(i, 0);
}
}  // namespace detail

// While alive, stages called on this thread run their parallel parts on `pool`
// (nullptr: on this thread only). Scopes nest; the previous pool comes back at the end.
class ParallelScope {
 public:
  explicit ParallelScope(ThreadPool* pool) : previous_(detail::current_pool()) { detail::current_pool() = pool; }
  explicit ParallelScope(ThreadPool& pool) : ParallelScope(&pool) {}
  ~ParallelScope() { detail::current_pool() = previous_; }
  ParallelScope(const ParallelScope&) = delete;
  ParallelScope& operator=(const ParallelScope&) = delete;

 private:
  ThreadPool* previous_;
};

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

inline ThreadPool::ThreadPool(int threads) {
  const int total = threads <= 0 ? hardware_threads() : threads;
#ifndef T2H_NO_THREADS
  for (int slot = 1; slot < total; ++slot) workers_.emplace_back([this, slot] { worker_loop(slot); });
#else
  (void)total;
#endif
}

inline ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(sleep_mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (std::thread& w : workers_) w.join();
}

inline void ThreadPool::work_on(uint32_t epoch, int slot) {
  const Job& job = jobs_[epoch & 1];
  uint64_t claim = claim_.load(std::memory_order_acquire);
  for (;;) {
    if (uint32_t(claim >> 32) != epoch || int64_t(claim & 0xffffffffu) >= job.count.load(std::memory_order_relaxed)) return;
    if (!claim_.compare_exchange_weak(claim, claim + 1, std::memory_order_acq_rel, std::memory_order_acquire)) continue;
    // Piece i of job `epoch` is ours; the job cannot end before we finish it.
    const int64_t i = int64_t(claim & 0xffffffffu);
    const Call call = job.call.load(std::memory_order_relaxed);
    void* context = job.context.load(std::memory_order_relaxed);
#if defined(__cpp_exceptions)
    try {
      call(context, i, slot);
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex_);
      if (!error_) error_ = std::current_exception();
    }
#else  // built without exceptions (the WebAssembly module): nothing can throw
    call(context, i, slot);
#endif
    done_.fetch_add(1, std::memory_order_acq_rel);
    claim = claim_.load(std::memory_order_acquire);
  }
}

inline void ThreadPool::run(int64_t count, Call call, void* context) {
  bool idle = false;
  if (workers_.empty() || count >= (int64_t(1) << 32) || !busy_.compare_exchange_strong(idle, true, std::memory_order_acquire)) {
    for (int64_t i = 0; i < count; ++i) call(context, i, 0);  // busy (another caller, or nested)
    return;
  }
  const uint32_t epoch = uint32_t(claim_.load(std::memory_order_relaxed) >> 32) + 1;
  Job& job = jobs_[epoch & 1];
  job.call.store(call, std::memory_order_relaxed);
  job.context.store(context, std::memory_order_relaxed);
  job.count.store(count, std::memory_order_relaxed);
  done_.store(0, std::memory_order_relaxed);
  error_ = nullptr;
  {
    std::lock_guard<std::mutex> lock(sleep_mutex_);  // a worker about to sleep sees the new epoch
    claim_.store(uint64_t(epoch) << 32, std::memory_order_release);
  }
  wake_.notify_all();
  // The caller works too, and waits only for pieces in progress: a worker the OS has not
  // scheduled yet does not hold the job up (on a busy machine the caller does it all).
  work_on(epoch, 0);
  while (done_.load(std::memory_order_acquire) < count) std::this_thread::yield();
  std::exception_ptr error = error_;
  busy_.store(false, std::memory_order_release);
#if defined(__cpp_exceptions)
  if (error) std::rethrow_exception(error);
#endif
}

inline void ThreadPool::worker_loop(int slot) {
  uint32_t seen = 0;
  auto epoch = [&] { return uint32_t(claim_.load(std::memory_order_acquire) >> 32); };
  for (;;) {
    // Spin ~50 µs for the next job before sleeping: the stages' jobs come in quick bursts.
    const auto spin_until = std::chrono::steady_clock::now() + std::chrono::microseconds(50);
    while (epoch() == seen && std::chrono::steady_clock::now() < spin_until) std::this_thread::yield();
    if (epoch() == seen) {
      std::unique_lock<std::mutex> lock(sleep_mutex_);
      wake_.wait(lock, [&] { return stop_ || epoch() != seen; });
      if (stop_) return;
    }
    seen = epoch();
    work_on(seen, slot);
  }
}

}  // namespace t2h
