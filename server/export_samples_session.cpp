#include "server/export_samples_session.hpp"

#include <algorithm>

#include "rpc/convert.hpp"

namespace safetymap::server {

ExportSamplesSession::ExportSamplesSession(Handlers& handlers,
                                           const pb::ExportSamplesRequest& request,
                                           pb::SampleHeader& header, Admission::Ticket& ticket)
    : export_(handlers.open_sample_export(request, header, ticket)) {}

void ExportSamplesSession::next_block(pb::SampleBlock* out) {
  const int count =
      static_cast<int>(std::min<std::int64_t>(export_.samples_per_block, map().size() - next_));
  rpc::to_proto(map(), next_, count, out);
  next_ += count;
}

}  // namespace safetymap::server
