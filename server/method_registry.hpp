#pragma once
// The methods of safetymap.v1.SafetyMap as the server serves them: one row per RPC of the
// service descriptor (rpc/methods.hpp), whichever transport brings the call. The role table
// (server/auth.cpp), where each call runs over gRPC (server/grpc_service.cpp) and over the JSON
// API (server/http_api.cpp), and their completeness checks all come from here;
// check_method_registry() holds the rows to the descriptor at startup.
#include <cstddef>
#include <span>
#include <string_view>

#include <google/protobuf/descriptor.h>

#include "server/auth.hpp"

namespace safetymap::server {

/// Where a call's handler runs: inline on the transport's thread (short calls that never reach
/// the database), on the pool (calls that may wait on the database), or on the heavy pool (map
/// builds, whole-map work and trajectory checks: a lower CPU priority, and a limit of such calls
/// running per caller).
enum class RunOn { kInline, kPool, kHeavyPool };

/// How the call's messages flow, as the descriptor says.
enum class Streaming { kUnary, kServerStream, kBidi };

/// A QueryPoint batch of at most this many configurations of a robot in memory runs inline.
inline constexpr std::size_t kInlineBatch = 8;

struct MethodRow {
  std::string_view name;     // the method's name in the descriptor
  Role role;                 // the least role that may call it
  RunOn run_on;              // where it runs
  std::size_t inline_batch;  // > 0: a batch of at most this many runs inline (see run_on_for)
  Streaming streaming;
  std::string_view reply_bound;  // what bounds its reply before it is computed
  std::string_view handler;      // the Handlers member both transports call
};

/// Every row, in the descriptor's order.
std::span<const MethodRow> method_rows();

/// The row of `method`, or null for a name the registry does not have.
const MethodRow* find_method_row(std::string_view method);

/// The row of `method`; throws std::logic_error for a name the registry does not have.
const MethodRow& method_row(std::string_view method);

/// Where one call runs: inline when the row has an inline batch, the call's `batch` is at most
/// that and `nothing_waits` (its data is in memory); else `row.run_on`.
RunOn run_on_for(const MethodRow& row, std::size_t batch, bool nothing_waits);

/// Throws std::logic_error naming every method of `service` without a row, every row that
/// `service` does not have, and every row whose streaming kind is not the method's.
void check_method_registry(const google::protobuf::ServiceDescriptor& service);

const char* streaming_name(Streaming streaming);

}  // namespace safetymap::server
