#include "server/status.hpp"

#include <new>

#include "core/common/error.hpp"
#include "core/safety_map/safety_map.hpp"
#include "engine/names.hpp"
#include "engine/service.hpp"
#include "storage/error.hpp"

namespace safetymap::server {
namespace {

grpc::StatusCode storage_code(storage::ErrorKind kind) {
  using K = storage::ErrorKind;
  switch (kind) {
    case K::kNotFound:
      return grpc::StatusCode::NOT_FOUND;
    case K::kAlreadyExists:
      return grpc::StatusCode::ALREADY_EXISTS;
    case K::kInvalidArgument:
      return grpc::StatusCode::INVALID_ARGUMENT;
    case K::kBusy:
      return grpc::StatusCode::UNAVAILABLE;
    case K::kFull:
      return grpc::StatusCode::RESOURCE_EXHAUSTED;
    case K::kReadOnly:
      return grpc::StatusCode::FAILED_PRECONDITION;
    case K::kSchemaTooNew:
    case K::kIncompatibleSchema:
      return grpc::StatusCode::FAILED_PRECONDITION;
    case K::kCorrupt:
      return grpc::StatusCode::DATA_LOSS;
    case K::kIo:
      return grpc::StatusCode::UNAVAILABLE;  // the disk may recover; retry later
    case K::kInternal:
      return grpc::StatusCode::INTERNAL;
  }
  return grpc::StatusCode::INTERNAL;
}

}  // namespace

grpc::Status status_from_current_exception() {
  using grpc::Status;
  using grpc::StatusCode;
  try {
    throw;
  } catch (const InvalidInput& e) {
    return Status(StatusCode::INVALID_ARGUMENT, e.what());
  } catch (const NotApplicable& e) {
    return Status(StatusCode::FAILED_PRECONDITION, e.what());
  } catch (const engine::NotFound& e) {
    return Status(StatusCode::NOT_FOUND, e.what());
  } catch (const Cancelled& e) {
    return Status(StatusCode::CANCELLED, e.what());
  } catch (const LimitExceeded& e) {
    return Status(StatusCode::RESOURCE_EXHAUSTED, e.what());
  } catch (const Unavailable& e) {
    return Status(StatusCode::UNAVAILABLE, e.what());
  } catch (const storage::StorageError& e) {
    return Status(
        storage_code(e.kind()),
        std::string("storage (") + std::string(storage::to_string(e.kind())) + "): " + e.what());
  } catch (const std::bad_alloc&) {
    return Status(StatusCode::RESOURCE_EXHAUSTED, "out of memory");
  } catch (const std::exception& e) {
    return Status(StatusCode::INTERNAL, std::string("internal error: ") + e.what());
  } catch (...) {
    return Status(StatusCode::INTERNAL, "internal error: unknown exception");
  }
}

grpc::Status bounded(const grpc::Status& status) {
  if (status.ok()) return status;
  return grpc::Status(status.error_code(),
                      engine::bounded_message(status.error_message(), kMaxStatusMessageBytes),
                      status.error_details());
}

}  // namespace safetymap::server
