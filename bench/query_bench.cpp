// QueryPoint without gRPC, per call of one configuration (the load benchmark's request: PUMA 560,
// the paper's payload, one point of interest, every velocity mode): the whole handler (checks,
// conversion, physics, reply) against the engine's physics alone and against one serialise +
// parse of the request and the reply (the least the transport does with them). The printed
// ratios are each reference's share of the handler's time.
#include <benchmark/benchmark.h>
#include <google/protobuf/arena.h>

#include <atomic>
#include <memory>
#include <random>
#include <vector>

#include "bench/ratio_reporter.hpp"
#include "engine/service.hpp"
#include "rpc/convert.hpp"
#include "server/handlers.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace {

using namespace safetymap;
namespace pb = ::safetymap::v1;

void set_vec3(double x, double y, double z, pb::Vec3* out) {
  out->set_x(x);
  out->set_y(y);
  out->set_z(z);
}

struct Fixture {
  Fixture() : store(":memory:"), service(store), handlers(service, server::RequestLimits{}) {
    service.register_shipped_robots();
    model = service.robot_model("puma560").model;
    pb::QueryPointRequest base;
    base.set_robot("puma560");
    set_vec3(1, 0, 0, base.mutable_direction());
    set_vec3(0, 0, 1, base.mutable_axis());
    pb::Payload* payload = base.mutable_payload();
    payload->set_mass_kg(2.0);
    set_vec3(0.05, 0.01, 0.015, payload->mutable_com_m());
    payload->mutable_inertia_kgm2()->set_ixx(0.2);
    payload->mutable_inertia_kgm2()->set_iyy(0.3);
    payload->mutable_inertia_kgm2()->set_izz(0.4);
    set_vec3(0, 0, 0.1, base.add_points()->mutable_position_m());
    std::mt19937_64 random(7);
    for (int k = 0; k < 256; ++k) {
      pb::QueryPointRequest& request = requests.emplace_back(base);
      auto* q = request.add_configurations()->mutable_joint_positions_rad();
      for (int i = 0; i < model->dof(); ++i) {
        q->Add(std::uniform_real_distribution<double>(model->dof_at(i).lower,
                                                      model->dof_at(i).upper)(random));
      }
    }
    query = rpc::from_proto(requests[0]);
  }
  storage::SqliteStore store;
  engine::Service service;
  server::Handlers handlers;
  std::shared_ptr<const Model> model;
  std::vector<pb::QueryPointRequest> requests;
  engine::QueryRequest query;
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

VecX positions(const pb::QueryPointRequest& request) {
  const auto& q = request.configurations(0).joint_positions_rad();
  return Eigen::Map<const VecX>(q.data(), q.size());
}

// The server's default budget; each call holds a ticket as in safetymapd.
server::Admission& admission() {
  static server::Admission instance{server::AdmissionLimits{}};
  return instance;
}

void BM_Ours_Handler(benchmark::State& state) {
  Fixture& f = fixture();
  const std::atomic<bool> cancel{false};
  alignas(16) static char first_block[64 << 10];
  google::protobuf::ArenaOptions options;
  options.initial_block = first_block;
  options.initial_block_size = sizeof(first_block);
  std::size_t k = 0;
  for (auto _ : state) {
    google::protobuf::Arena arena(options);
    auto* response = google::protobuf::Arena::CreateMessage<pb::QueryPointResponse>(&arena);
    server::Admission::Ticket ticket;
    admission().open(ticket, "bench");
    f.handlers.query_point(f.requests[k++ & 255], *response, cancel, ticket);
    benchmark::DoNotOptimize(response);
  }
}

void BM_Physics_Handler(benchmark::State& state) {
  Fixture& f = fixture();
  std::vector<VecX> qs;
  for (const auto& r : f.requests) qs.push_back(positions(r));
  std::size_t k = 0;
  for (auto _ : state) {
    engine::QueryResult result = engine::Service::query(f.model, qs[k++ & 255], f.query);
    benchmark::DoNotOptimize(result.tip_mass.mass_kg);
  }
}

void BM_Wire_Handler(benchmark::State& state) {
  Fixture& f = fixture();
  const std::atomic<bool> cancel{false};
  std::vector<pb::QueryPointResponse> replies(256);
  for (int k = 0; k < 256; ++k) {
    server::Admission::Ticket ticket;
    admission().open(ticket, "bench");
    f.handlers.query_point(f.requests[k], replies[k], cancel, ticket);
  }
  std::string bytes;
  pb::QueryPointRequest request;
  pb::QueryPointResponse reply;
  std::size_t k = 0;
  for (auto _ : state) {
    const std::size_t i = k++ & 255;
    f.requests[i].SerializeToString(&bytes);
    request.ParseFromString(bytes);
    replies[i].SerializeToString(&bytes);
    reply.ParseFromString(bytes);
    benchmark::DoNotOptimize(reply.results_size());
  }
  state.counters["reply_bytes"] = static_cast<double>(replies[0].ByteSizeLong());
}

BENCHMARK(BM_Ours_Handler)->MinTime(0.5);
BENCHMARK(BM_Physics_Handler)->MinTime(0.5);
BENCHMARK(BM_Wire_Handler)->MinTime(0.5);

}  // namespace

int main(int argc, char** argv) {
  return safetymap::bench::run_with_ratios(
      argc, argv, {{"Ours_Handler", "Physics_Handler"}, {"Ours_Handler", "Wire_Handler"}});
}
