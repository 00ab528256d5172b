#pragma once
// One ExportSamples stream's blocks, whichever transport sends them (the gRPC reactor, the JSON
// API's NDJSON lines): the map opened once, then cut into blocks one at a time, each when the one
// before has been sent, so that a stream of any length holds two blocks.
#include <cstdint>

#include "core/safety_map/safety_map.hpp"
#include "safetymap/v1/safetymap.pb.h"
#include "server/admission.hpp"
#include "server/handlers.hpp"

namespace safetymap::server {

class ExportSamplesSession {
 public:
  /// Opens the export of `request` (Handlers::open_sample_export): fills `header` and reserves
  /// two blocks on `ticket`. Throws as the handler does.
  ExportSamplesSession(Handlers& handlers, const pb::ExportSamplesRequest& request,
                       pb::SampleHeader& header, Admission::Ticket& ticket);

  const SafetyMap& map() const { return *export_.handle.map; }
  int samples_per_block() const { return export_.samples_per_block; }

  /// Whether every sample has been cut.
  bool done() const { return next_ >= map().size(); }
  /// Cuts the next block (at most samples_per_block samples) into `out`; only when !done().
  void next_block(pb::SampleBlock* out);

 private:
  Handlers::SampleExport export_;
  std::int64_t next_ = 0;
};

}  // namespace safetymap::server
