// PostgreSQL 15 against SQLite, and replicas over one PostgreSQL, in one run (docs/benchmarks.md,
// section 4). It starts its own PostgreSQL (tests/support/postgres_server.hpp,
// with fsync on, as SQLite's synchronous=FULL is) and the real safetymapd and safetymap-load:
//   Store*/...        put_map / read_blobs of a real 100 000-sample PUMA 560 map through Store
//   ColdStart*/...    safetymapd over 10 stored maps: start to SERVING, and to every map's first
//                     GetMap answered (read from the database and decoded)
//   QueryPoint/...    safetymap-load's QueryPoint through one replica and through two behind one
//                     ipv4: target (round robin); per call: wall time, server and client CPU
//   Visibility/...    a robot registered on replica A found on B; a delete on A reaching B
//   StoreLookups/...  the small reads of every call (a map by id, its robot by name and id, the
//                     map by robot and parameters) over the 10 maps, on SQLite and on
//                     PostgreSQL, with each connection's prepared statements cached (the
//                     default) and without
// The ratios printed at the end are SQLite's time over PostgreSQL's, and one replica's time per
// call over two replicas'; the load average is printed before and after.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "bench/ratio_reporter.hpp"
#include "load/cpu_usage.hpp"
#include "storage/postgres/postgres_store.hpp"
#include "storage/sqlite/sqlite_store.hpp"
#include "storage/store_copy.hpp"
#include "storage/store_url.hpp"
#include "tests/server/server_harness.hpp"
#include "tests/support/postgres_server.hpp"

namespace {

namespace harness = safetymap::testing;
namespace storage = safetymap::storage;
using harness::Clock;
using harness::ServerProcess;
using harness::TempDir;
using harness::WaitFor;
namespace pb = ::safetymap::v1;
namespace health = ::grpc::health::v1;

constexpr int kColdStartMaps = 10;
constexpr std::int64_t kColdStartSamples = 20000;
constexpr std::int64_t kBigMapSamples = 100000;
constexpr int kVisibilityTrials = 200;
const std::string kLoadBinary = std::string(SAFETYMAP_BINARY_DIR) + "/load/safetymap-load";

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string load_average() {
  std::ifstream file("/proc/loadavg");
  std::string one, five, fifteen;
  file >> one >> five >> fifteen;
  return one + " " + five + " " + fifteen;
}

[[noreturn]] void fail(const std::string& what) {
  std::fprintf(stderr, "store_bench: %s\n", what.c_str());
  std::exit(1);
}

void require_serving(ServerProcess& server, const std::string& what) {
  if (server.port() == 0 || server.health_status() != health::HealthCheckResponse::SERVING)
    fail(what + ": safetymapd is not serving; log:\n" + server.log());
}

// Everything the benchmarks share, made once: the PostgreSQL cluster, an SQLite file and a
// PostgreSQL database each holding the same 10 maps (copied by `safetymap migrate`), and the
// blobs of a 100 000-sample map as the engine stores them.
struct Setup {
  safetymap::test::PostgresServer postgres{/*durable=*/true};
  TempDir dir;
  std::string sqlite_maps = dir.file("maps.db");
  std::string sqlite_big_map = dir.file("big.db");
  std::string postgres_maps = postgres.uri(postgres.create_database());
  std::vector<std::int64_t> map_ids;
  storage::NewRobot big_robot;
  storage::NewMap big_map;

  Setup() {
    {
      ServerProcess server(dir, sqlite_maps);
      require_serving(server, "building the maps");
      auto stub = server.stub();
      const char* robots[] = {"puma560", "panda", "ur5e"};
      for (int i = 0; i < kColdStartMaps; ++i) {
        const auto run = harness::build(*stub, robots[i % 3],
                                        harness::small_map(kColdStartSamples, 100 + i), 600);
        if (!run.status.ok()) fail("BuildMap: " + run.status.error_message());
        map_ids.push_back(run.result.map().map_id());
      }
    }
    const auto copied =
        harness::run_cli("migrate --from " + sqlite_maps + " --to '" + postgres_maps + "'");
    if (copied.status != 0) fail("safetymap migrate: " + copied.err);
    // The big map in a file of its own: the cold starts open the 10 maps only.
    ServerProcess server(dir, sqlite_big_map);
    require_serving(server, "building the big map");
    const auto big =
        harness::build(*server.stub(), "puma560", harness::small_map(kBigMapSamples, 7), 600);
    if (!big.status.ok()) fail("BuildMap: " + big.status.error_message());
    server.stop(SIGTERM);
    read_big_map(big.result.map().map_id());
  }

  void read_big_map(std::int64_t map_id) {
    storage::OpenedStore opened = storage::open_store(sqlite_big_map, {});
    const auto record = opened.store->get_map(map_id);
    const auto robot = opened.store->get_robot(record->robot_id);
    big_robot = {robot->name, robot->urdf, robot->base_link, robot->tip_link,
                 robot->overrides_json};
    big_map = {0, record->params_json, record->params_hash, record->sample_count, {}};
    for (const char* kind : {storage::kParamsBlob, storage::kSamplesBlob}) {
      for (storage::Blob& blob : opened.store->read_blobs(map_id, kind))
        big_map.blobs.push_back(std::move(blob));
    }
  }

  std::size_t big_map_bytes() const {
    std::size_t bytes = 0;
    for (const storage::Blob& blob : big_map.blobs) bytes += blob.data.size();
    return bytes;
  }
};

Setup* setup = nullptr;

// A new, empty database of the backend: an SQLite file, or a PostgreSQL database.
std::string fresh_database(bool postgres, const TempDir& dir, int n) {
  return postgres ? setup->postgres.uri(setup->postgres.create_database())
                  : dir.file("store" + std::to_string(n) + ".db");
}

void store_big_map(benchmark::State& state, bool postgres) {
  TempDir dir;
  int n = 0;
  for (auto _ : state) {
    storage::OpenedStore opened = storage::open_store(fresh_database(postgres, dir, n++), {});
    storage::NewMap map = setup->big_map;
    map.robot_id = opened.store->put_robot(setup->big_robot).id;
    const auto start = Clock::now();
    benchmark::DoNotOptimize(opened.store->put_map(map));
    state.SetIterationTime(seconds_since(start));
  }
  state.counters["MB"] = static_cast<double>(setup->big_map_bytes()) / 1e6;
  state.counters["blobs"] = static_cast<double>(setup->big_map.blobs.size());
}

void load_big_map(benchmark::State& state, bool postgres) {
  TempDir dir;
  storage::OpenedStore opened = storage::open_store(fresh_database(postgres, dir, 0), {});
  storage::NewMap map = setup->big_map;
  map.robot_id = opened.store->put_robot(setup->big_robot).id;
  const std::int64_t map_id = opened.store->put_map(map).id;
  for (auto _ : state) {
    const auto start = Clock::now();
    for (const char* kind : {storage::kParamsBlob, storage::kSamplesBlob})
      benchmark::DoNotOptimize(opened.store->read_blobs(map_id, kind));
    state.SetIterationTime(seconds_since(start));
  }
  state.counters["MB"] = static_cast<double>(setup->big_map_bytes()) / 1e6;
}

// Every map's record, its robot by name and by id, and the map again by robot and parameters:
// the reads a call makes before its work, 4 statements per map.
std::unique_ptr<storage::Store> lookup_store(bool postgres, bool cached) {
  if (postgres) {
    storage::PostgresStoreOptions options;
    options.statement_cache = cached ? storage::PostgresStoreOptions{}.statement_cache : 0;
    return std::make_unique<storage::PostgresStore>(setup->postgres_maps, options);
  }
  storage::SqliteStoreOptions options;
  options.statement_cache = cached ? storage::SqliteStoreOptions{}.statement_cache : 0;
  options.check_integrity = false;
  return std::make_unique<storage::SqliteStore>(setup->sqlite_maps, options);
}

void lookups(benchmark::State& state, bool postgres, bool cached) {
  const std::unique_ptr<storage::Store> opened = lookup_store(postgres, cached);
  const storage::Store& store = *opened;
  for (auto _ : state) {
    for (std::int64_t id : setup->map_ids) {
      const auto map = store.get_map(id);
      const auto robot = store.get_robot(map->robot_id);
      benchmark::DoNotOptimize(store.find_robot_by_name(robot->name));
      benchmark::DoNotOptimize(store.find_map(map->robot_id, map->params_hash));
    }
  }
  state.counters["reads"] = benchmark::Counter(4.0 * static_cast<double>(setup->map_ids.size()),
                                               benchmark::Counter::kIsIterationInvariantRate);
}

// From exec to health SERVING (polled every millisecond once the port is known; the port file
// itself is polled every 10 ms), and on to every map's first GetMap answered, one after the other.
void cold_start(benchmark::State& state, bool postgres, bool until_maps) {
  const std::string db = postgres ? setup->postgres_maps : setup->sqlite_maps;
  TempDir dir;
  double serving_sum = 0, maps_sum = 0;
  for (auto _ : state) {
    const auto start = Clock::now();
    ServerProcess server(dir, db, {}, WaitFor::kPort);
    while (server.health_status() != health::HealthCheckResponse::SERVING) {
      if (!server.running() || seconds_since(start) > 120) fail("cold start: " + server.log());
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    const double serving = seconds_since(start);
    auto stub = server.stub();
    for (std::int64_t id : setup->map_ids) {
      pb::GetMapRequest request;
      request.mutable_map()->set_map_id(id);
      pb::GetMapResponse response;
      const grpc::Status status = stub->GetMap(harness::context(120).get(), request, &response);
      if (!status.ok()) fail("GetMap " + std::to_string(id) + ": " + status.error_message());
    }
    const double all_maps = seconds_since(start);
    serving_sum += serving;
    maps_sum += all_maps;
    state.SetIterationTime(until_maps ? all_maps : serving);
    server.stop(SIGTERM);
  }
  state.counters["maps"] = kColdStartMaps;
  state.counters["serving_ms"] = 1e3 * serving_sum / static_cast<double>(state.iterations());
  state.counters["all_maps_ms"] = 1e3 * maps_sum / static_cast<double>(state.iterations());
}

double process_cpu_s(pid_t pid) {
  std::string error;
  const auto seconds = safetymap::load::ServerCpu("", pid).read(error);
  if (!seconds) fail("CPU of " + std::to_string(pid) + ": " + error);
  return *seconds;
}

nlohmann::json run_load(const std::string& target, const std::string& extra, double seconds) {
  const std::string args = "--server " + target +
                           " --workload query --payload-mass 2 --payload-com 0.05,0.01,0.015"
                           " --payload-inertia 0.2,0.3,0.4,0,0,0 --poi 0,0,0.1 --axis 0,0,1"
                           " --connections 2 --in-flight 8 --no-progress --json --duration " +
                           std::to_string(seconds) + " " + extra;
  const auto run = harness::run_cli(args, kLoadBinary);
  if (run.status != 0) fail("safetymap-load " + args + ": " + run.err + run.out);
  return nlohmann::json::parse(run.out);
}

// QueryPoint through `replicas` safetymapd over the same database. The iteration time is the
// wall time per call; the servers' CPU is read from /proc around a run without warm-up (after
// a warm-up run of its own), so that it covers exactly the measured calls.
void query_throughput(benchmark::State& state, int replicas) {
  TempDir dir;
  std::vector<std::unique_ptr<ServerProcess>> servers;
  std::string target = "ipv4:";
  for (int i = 0; i < replicas; ++i) {
    servers.push_back(std::make_unique<ServerProcess>(dir, setup->postgres_maps));
    require_serving(*servers.back(), "QueryPoint");
    target += (i ? "," : "") + servers.back()->address();
  }
  const std::string one_pid = " --server-pid " + std::to_string(servers[0]->pid());
  for (auto _ : state) {
    run_load(target, "--warmup 0", 1.0);
    std::vector<double> before;
    for (const auto& s : servers) before.push_back(process_cpu_s(s->pid()));
    const nlohmann::json report =
        run_load(target, "--warmup 0" + (replicas == 1 ? one_pid : std::string()), 5.0);
    std::string split;
    double server_cpu = 0;
    for (std::size_t i = 0; i < servers.size(); ++i) {
      const double used = process_cpu_s(servers[i]->pid()) - before[i];
      server_cpu += used;
      char text[32];
      std::snprintf(text, sizeof(text), "%s%.2f", i ? " / " : "", used);
      split += text;
    }
    const double calls = report["calls"].get<double>();
    if (report["errors"].get<double>() != 0) fail("QueryPoint errors: " + report.dump());
    state.SetIterationTime(report["measured_s"].get<double>() / calls);
    state.counters["calls_per_s"] = report["calls_per_s"].get<double>();
    state.counters["p50_ms"] = report["latency_ms"]["p50"].get<double>();
    state.counters["p99_ms"] = report["latency_ms"]["p99"].get<double>();
    state.counters["server_cpu_us"] = 1e6 * server_cpu / calls;
    state.counters["client_cpu_us"] = 1e6 * report["client_cpu_s_per_call"].get<double>();
    if (replicas == 1 && report["server_cpu_s_per_call"].is_number())
      state.counters["load_server_cpu_us"] = 1e6 * report["server_cpu_s_per_call"].get<double>();
    state.SetLabel("server CPU s per replica: " + split);
  }
}

double percentile(std::vector<double> values, double p) {
  std::sort(values.begin(), values.end());
  const std::size_t at = static_cast<std::size_t>(p * static_cast<double>(values.size() - 1) + 0.5);
  return values[std::min(at, values.size() - 1)];
}

grpc::StatusCode get_robot(pb::SafetyMap::Stub& stub, const std::string& name) {
  pb::GetRobotRequest request;
  request.set_robot(name);
  pb::GetRobotResponse response;
  return stub.GetRobot(harness::context().get(), request, &response).error_code();
}

// Waits (GetRobot on `stub` back to back, at most 10 s) for `want`; the seconds it took.
double wait_for(pb::SafetyMap::Stub& stub, const std::string& name, grpc::StatusCode want) {
  const auto start = Clock::now();
  while (get_robot(stub, name) != want) {
    if (seconds_since(start) > 10) fail("robot " + name + " did not reach the other replica");
  }
  return seconds_since(start);
}

// A robot registered on A, then GetRobot on B until it is found (B reads the database on a
// miss); then deleted on A, and GetRobot on B (which has it cached now) until NOT_FOUND (the
// notification). Each from the writing call's return; the iteration time is the mean of the
// first.
void visibility(benchmark::State& state) {
  TempDir dir;
  ServerProcess a(dir, setup->postgres_maps);
  ServerProcess b(dir, setup->postgres_maps);
  require_serving(a, "visibility A");
  require_serving(b, "visibility B");
  auto on_a = a.stub();
  auto on_b = b.stub();
  int round = 0;
  for (auto _ : state) {
    std::vector<double> found, not_found;
    for (int trial = 0; trial < kVisibilityTrials; ++trial) {
      const std::string name = "visible_" + std::to_string(round++);
      pb::RegisterRobotRequest request;
      request.set_name(name);
      request.set_urdf(harness::kPlanarUrdf);
      pb::RegisterRobotResponse registered;
      const grpc::Status status =
          on_a->RegisterRobot(harness::context().get(), request, &registered);
      if (!status.ok()) fail("RegisterRobot: " + status.error_message());
      found.push_back(wait_for(*on_b, name, grpc::StatusCode::OK));
      pb::DeleteRobotRequest del;
      del.set_robot(name);
      pb::DeleteRobotResponse deleted;
      const grpc::Status gone = on_a->DeleteRobot(harness::context().get(), del, &deleted);
      if (!gone.ok()) fail("DeleteRobot: " + gone.error_message());
      not_found.push_back(wait_for(*on_b, name, grpc::StatusCode::NOT_FOUND));
    }
    double sum = 0;
    for (double s : found) sum += s;
    state.SetIterationTime(sum / static_cast<double>(found.size()));
    state.counters["trials"] = static_cast<double>(found.size());
    state.counters["found_p50_ms"] = 1e3 * percentile(found, 0.50);
    state.counters["found_p99_ms"] = 1e3 * percentile(found, 0.99);
    state.counters["found_max_ms"] = 1e3 * percentile(found, 1.0);
    state.counters["gone_p50_ms"] = 1e3 * percentile(not_found, 0.50);
    state.counters["gone_p99_ms"] = 1e3 * percentile(not_found, 0.99);
    state.counters["gone_max_ms"] = 1e3 * percentile(not_found, 1.0);
  }
}

void register_benchmarks() {
  for (const bool postgres : {false, true}) {
    const std::string backend = postgres ? "Postgres" : "Sqlite";
    benchmark::RegisterBenchmark(("StorePut100k/" + backend).c_str(), store_big_map, postgres)
        ->UseManualTime()
        ->Iterations(3)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("StoreLoad100k/" + backend).c_str(), load_big_map, postgres)
        ->UseManualTime()
        ->Iterations(5)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("ColdStartServing/" + backend).c_str(), cold_start, postgres,
                                 false)
        ->UseManualTime()
        ->Iterations(3)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("ColdStartAllMaps/" + backend).c_str(), cold_start, postgres,
                                 true)
        ->UseManualTime()
        ->Iterations(3)
        ->Unit(benchmark::kMillisecond);
  }
  for (const int replicas : {1, 2}) {
    benchmark::RegisterBenchmark(
        (std::string("QueryPoint/") + (replicas == 1 ? "OneReplica" : "TwoReplicas")).c_str(),
        query_throughput, replicas)
        ->UseManualTime()
        ->Iterations(1)
        ->Unit(benchmark::kMicrosecond);
  }
  for (const bool postgres : {false, true}) {
    for (const bool cached : {true, false}) {
      const std::string name = std::string("StoreLookups/") + (postgres ? "Postgres" : "Sqlite") +
                               (cached ? "/Cached" : "/Uncached");
      benchmark::RegisterBenchmark(name.c_str(), lookups, postgres, cached)
          ->MinTime(1.0)
          ->Unit(benchmark::kMicrosecond);
    }
  }
  benchmark::RegisterBenchmark("Visibility/ReplicaAToB", visibility)
      ->UseManualTime()
      ->Iterations(1)
      ->Unit(benchmark::kMillisecond);
}

}  // namespace

int main(int argc, char** argv) {
  std::printf("load average at the start: %s\n", load_average().c_str());
  const auto start = Clock::now();
  Setup shared;
  setup = &shared;
  std::printf("set-up (maps built and copied): %.1f s, load average %s\n", seconds_since(start),
              load_average().c_str());
  register_benchmarks();
  const int status = safetymap::bench::run_with_ratios(
      argc, argv, {{"Postgres", "Sqlite"}, {"TwoReplicas", "OneReplica"}, {"Cached", "Uncached"}});
  std::printf("load average at the end: %s (whole run %.0f s)\n", load_average().c_str(),
              seconds_since(start));
  setup = nullptr;
  return status;
}
