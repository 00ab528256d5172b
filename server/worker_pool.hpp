#pragma once
// A fixed pool of threads for the calls that block (map builds, payload on a map, database
// writes), so that gRPC's callback threads never wait on them. The queue is bounded, in all and
// per caller: a full queue refuses new work (the caller answers RESOURCE_EXHAUSTED). Queued jobs
// are taken from their callers in turn, and a caller may have at most a set number of jobs
// running at once: its other jobs wait while other callers' jobs run, so one caller's backlog
// delays another caller by at most one job per caller ahead of it.
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <list>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace safetymap::server {

struct WorkerPoolOptions {
  std::size_t threads = 4;
  std::size_t max_queue = 1024;             // queued jobs of all callers
  std::size_t max_queue_per_caller = 1024;  // queued jobs of one caller
  std::size_t max_running_per_caller = 0;   // 0: as many as there are threads
  int nice = 0;  // > 0: lower CPU priority of the threads (and of the threads they start)
};

class WorkerPool {
 public:
  enum class Submitted { kQueued, kFull, kCallerFull, kStopping };
  struct Load {
    std::size_t running = 0, queued = 0;
  };

  explicit WorkerPool(const WorkerPoolOptions& options);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  /// Queues a job of `caller`.
  Submitted submit(const std::string& caller, std::function<void()> job);
  /// Runs every queued job, then joins the threads. Idempotent.
  void stop();

  const WorkerPoolOptions& options() const { return options_; }
  std::size_t threads() const { return threads_.size(); }
  Load load() const;

 private:
  struct Caller {
    std::deque<std::function<void()>> jobs;
    std::size_t running = 0;
  };
  void run();
  // The first caller in turn whose running jobs are below the limit; callers_.end() if none.
  std::map<std::string, Caller>::iterator next_runnable();

  WorkerPoolOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::map<std::string, Caller> callers_;  // with queued or running jobs
  std::list<std::string> turn_;            // callers with queued jobs, next first
  std::size_t queued_ = 0, running_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace safetymap::server
