// StorageConcurrency: reader threads and writer threads (and writer processes) at once, for a fixed
// amount of work, on every backend. No operation may fail (in particular none may see a busy or
// lock error), every read must return exactly what was written, and a map is never visible
// without all of its blobs.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <mutex>
#include <set>
#include <thread>

#include "backends.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::storage {
namespace {

using test::blobs_of_kind;
using test::make_map;
using test::make_robot;
using ::testing::IsEmpty;

// Every map in these tests is derived from its seed, so any reader can check any map it sees.
constexpr std::size_t kBlobsPerMap = 3;
constexpr std::size_t kBlobSize = 48 * 1024;

NewMap seeded_map(std::int64_t robot_id, std::uint64_t seed) {
  return make_map(robot_id, "seed-" + std::to_string(seed), kBlobsPerMap, kBlobSize, seed);
}

std::uint64_t seed_of(const MapRecord& record) {
  return std::stoull(record.params_hash.substr(std::string("seed-").size()));
}

// Collects failures from worker threads (a worker must not let an exception escape).
class FailureLog {
 public:
  template <typename Body>
  void run(const std::string& who, Body&& body) {
    try {
      body();
    } catch (const StorageError& error) {
      add(who + ": StorageError (" + std::string(to_string(error.kind())) + "): " + error.what());
    } catch (const std::exception& error) {
      add(who + ": " + error.what());
    }
  }
  void add(const std::string& failure) {
    std::lock_guard lock(mutex_);
    failures_.push_back(failure);
  }
  std::vector<std::string> get() {
    std::lock_guard lock(mutex_);
    return failures_;
  }

 private:
  std::mutex mutex_;
  std::vector<std::string> failures_;
};

// Checks that a visible map is complete and bit-exact.
void check_map(const Store& store, const MapRecord& record, FailureLog& failures) {
  const NewMap expected = seeded_map(record.robot_id, seed_of(record));
  if (record.checksum != map_checksum(expected.blobs)) {
    failures.add("map " + std::to_string(record.id) + " has a wrong checksum");
  }
  if (store.read_blobs(record.id, "samples") != blobs_of_kind(expected, "samples") ||
      store.read_blobs(record.id, "summary") != blobs_of_kind(expected, "summary")) {
    failures.add("map " + std::to_string(record.id) + " has wrong or missing blobs");
  }
}

struct Workload {
  int readers = 6;
  int reads_each = 25;
  int writers = 3;
  int writes_each = 6;
};

// Runs readers and writers at once. Writer w uses writer_stores[w % size]; reader r uses
// reader_stores[r % size].
void run_workload(const std::vector<Store*>& writer_stores,
                  const std::vector<Store*>& reader_stores, std::int64_t robot_id,
                  const Workload& load, FailureLog& failures) {
  std::atomic<int> writers_done = 0;
  std::vector<std::thread> threads;
  for (int w = 0; w < load.writers; ++w) {
    threads.emplace_back([&, w] {
      Store& store = *writer_stores[w % writer_stores.size()];
      failures.run("writer " + std::to_string(w), [&] {
        for (int j = 0; j < load.writes_each; ++j) {
          const NewMap map = seeded_map(robot_id, 1000 + 100 * w + j);
          const MapRecord record = store.put_map(map);
          if (record.params_hash != map.params_hash) failures.add("put_map returned another map");
          // Everybody also stores the same robot and the same shared map: deduplicated races.
          store.put_robot(make_robot("arm"));
          store.put_map(seeded_map(robot_id, 999));
        }
      });
      ++writers_done;
    });
  }
  for (int r = 0; r < load.readers; ++r) {
    threads.emplace_back([&, r] {
      const Store& store = *reader_stores[r % reader_stores.size()];
      failures.run("reader " + std::to_string(r), [&] {
        for (int i = 0; i < load.reads_each; ++i) {
          const std::vector<MapRecord> maps = store.list_maps(robot_id);
          if (maps.empty()) {
            failures.add("no maps listed");
            continue;
          }
          // Check one listed map per iteration, rotating through them.
          check_map(store, maps[(static_cast<std::size_t>(r) + i) % maps.size()], failures);
          if (!store.find_robot_by_name("arm")) failures.add("robot vanished");
        }
      });
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(writers_done.load(), load.writers);
}

// After the workload: exactly the expected maps, each complete, no duplicates.
void check_final_state(const Store& store, std::int64_t robot_id, int preloaded,
                       const Workload& load, FailureLog& failures) {
  const std::vector<MapRecord> maps = store.list_maps(robot_id);
  std::set<std::string> hashes;
  for (const MapRecord& record : maps) {
    hashes.insert(record.params_hash);
    check_map(store, record, failures);
    store.verify_map(record.id);
  }
  EXPECT_EQ(hashes.size(), maps.size()) << "duplicate maps";
  EXPECT_EQ(maps.size(), static_cast<std::size_t>(preloaded + load.writers * load.writes_each + 1));
  EXPECT_EQ(store.list_robots().size(), 1u);
}

class StorageConcurrency : public test::BackendTest {
 protected:
  // A database with one robot and `preloaded` maps (seeds 1..preloaded).
  std::int64_t prepare(int preloaded) {
    const auto store = db_->open();
    const std::int64_t robot_id = store->put_robot(make_robot("arm")).id;
    for (int seed = 1; seed <= preloaded; ++seed) store->put_map(seeded_map(robot_id, seed));
    return robot_id;
  }

  FailureLog failures_;
};
SAFETYMAP_ON_EVERY_BACKEND(StorageConcurrency);

TEST_P(StorageConcurrency, ReadersAndWritersShareOneStore) {
  const std::int64_t robot_id = prepare(4);
  StoreOptions options;
  options.max_connections = 3;  // fewer than readers: some wait for a pooled connection
  const auto store = db_->open(options);
  const Workload load;
  run_workload({store.get()}, {store.get()}, robot_id, load, failures_);
  check_final_state(*store, robot_id, 4, load, failures_);
  EXPECT_THAT(failures_.get(), IsEmpty());
}

// Two stores on one database contend for its write lock like two processes (replicas) would;
// the busy timeout absorbs the waiting.
TEST_P(StorageConcurrency, ReadersAndWritersAcrossTwoStoresOnOneDatabase) {
  const std::int64_t robot_id = prepare(4);
  const auto first = db_->open();
  const auto second = db_->open();
  const Workload load{8, 20, 4, 5};
  run_workload({first.get(), second.get()}, {second.get(), first.get()}, robot_id, load, failures_);
  check_final_state(*first, robot_id, 4, load, failures_);
  EXPECT_THAT(failures_.get(), IsEmpty());
}

TEST(StorageSqliteConcurrency, InMemoryStoreSerializesSafely) {
  FailureLog failures;
  SqliteStore store(":memory:");
  const std::int64_t robot_id = store.put_robot(make_robot("arm")).id;
  store.put_map(seeded_map(robot_id, 1));
  const Workload load{4, 15, 3, 4};
  run_workload({&store}, {&store}, robot_id, load, failures);
  check_final_state(store, robot_id, 1, load, failures);
  EXPECT_THAT(failures.get(), IsEmpty());
}

// Writer processes (forked before this process opens the database) and reader threads at once.
TEST_P(StorageConcurrency, WriterProcessesAndReaderThreads) {
  const std::int64_t robot_id = prepare(2);
  constexpr int kProcesses = 2;
  constexpr int kMapsPerProcess = 6;
  std::vector<pid_t> children;
  for (int p = 0; p < kProcesses; ++p) {
    const pid_t pid = fork();
    if (pid == 0) {
      int code = 0;
      try {
        const auto store = db_->open();
        for (int j = 0; j < kMapsPerProcess; ++j)
          store->put_map(seeded_map(robot_id, 5000 + 100 * p + j));
      } catch (const std::exception& error) {
        std::fprintf(stderr, "writer process %d: %s\n", p, error.what());
        code = 1;
      }
      _exit(code);
    }
    ASSERT_GT(pid, 0);
    children.push_back(pid);
  }

  const auto opened = db_->open();
  const Store& store = *opened;
  const Workload readers_only{6, 25, 0, 0};
  std::vector<std::thread> threads;
  for (int r = 0; r < readers_only.readers; ++r) {
    threads.emplace_back([&, r] {
      failures_.run("reader " + std::to_string(r), [&] {
        for (int i = 0; i < readers_only.reads_each; ++i) {
          const std::vector<MapRecord> maps = store.list_maps(robot_id);
          check_map(store, maps[(static_cast<std::size_t>(r) + i) % maps.size()], failures_);
        }
      });
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (const pid_t pid : children) {
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "wait status " << status;
  }

  const std::vector<MapRecord> maps = store.list_maps(robot_id);
  EXPECT_EQ(maps.size(), static_cast<std::size_t>(2 + kProcesses * kMapsPerProcess));
  for (const MapRecord& record : maps) check_map(store, record, failures_);
  EXPECT_THAT(failures_.get(), IsEmpty());
}

}  // namespace
}  // namespace safetymap::storage
