#include "server/worker_pool.hpp"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

namespace safetymap::server {

WorkerPool::WorkerPool(const WorkerPoolOptions& options) : options_(options) {
  const std::size_t n = std::max<std::size_t>(1, options.threads);
  if (options_.max_running_per_caller == 0) options_.max_running_per_caller = n;
  for (std::size_t i = 0; i < n; ++i) threads_.emplace_back([this] { run(); });
}

WorkerPool::~WorkerPool() {
  stop();
}

WorkerPool::Submitted WorkerPool::submit(const std::string& caller, std::function<void()> job) {
  {
    std::lock_guard lock(mutex_);
    if (stopping_) return Submitted::kStopping;
    if (queued_ >= options_.max_queue) return Submitted::kFull;
    Caller& c = callers_[caller];
    if (c.jobs.size() >= options_.max_queue_per_caller) return Submitted::kCallerFull;
    if (c.jobs.empty()) turn_.push_back(caller);
    c.jobs.push_back(std::move(job));
    ++queued_;
  }
  ready_.notify_one();
  return Submitted::kQueued;
}

void WorkerPool::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
  }
  ready_.notify_all();
  for (std::thread& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
}

WorkerPool::Load WorkerPool::load() const {
  std::lock_guard lock(mutex_);
  return {running_, queued_};
}

std::map<std::string, WorkerPool::Caller>::iterator WorkerPool::next_runnable() {
  for (auto name = turn_.begin(); name != turn_.end(); ++name) {
    const auto it = callers_.find(*name);
    if (it->second.running < options_.max_running_per_caller) {
      turn_.erase(name);
      return it;
    }
  }
  return callers_.end();
}

void WorkerPool::run() {
  // Linux keeps a nice value per thread; threads started from here inherit it.
  if (options_.nice > 0)
    setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), options_.nice);
  for (;;) {
    std::function<void()> job;
    std::map<std::string, Caller>::iterator caller;
    {
      std::unique_lock lock(mutex_);
      ready_.wait(lock, [&] {
        if (stopping_ && queued_ == 0) return true;
        caller = next_runnable();
        return caller != callers_.end();
      });
      if (queued_ == 0) return;  // stopping and drained
      job = std::move(caller->second.jobs.front());
      caller->second.jobs.pop_front();
      --queued_;
      ++caller->second.running;
      ++running_;
      // Its next job waits for the other callers' turns.
      if (!caller->second.jobs.empty()) turn_.push_back(caller->first);
    }
    job();  // jobs catch their own exceptions
    {
      std::lock_guard lock(mutex_);
      --running_;
      if (--caller->second.running == 0 && caller->second.jobs.empty()) callers_.erase(caller);
    }
    ready_.notify_all();  // a caller at its limit may run again
  }
}

}  // namespace safetymap::server
