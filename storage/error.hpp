#pragma once
// Errors thrown by the storage layer. Every failure is a StorageError whose kind tells a server
// how to answer (NOT_FOUND, UNAVAILABLE, ...) and whose message names the failed operation.
#include <stdexcept>
#include <string>
#include <string_view>

namespace safetymap::storage {

enum class ErrorKind {
  kNotFound,            // a referenced robot or map does not exist
  kAlreadyExists,       // a unique name is taken by different content
  kInvalidArgument,     // a malformed request (empty name, duplicate blob, blob too big)
  kBusy,                // the database stayed locked longer than the busy timeout
  kFull,                // disk full or the configured size cap reached
  kReadOnly,            // a write on a read-only store or file
  kIo,                  // the file cannot be opened, read or written
  kCorrupt,             // SQLite corruption, failed integrity check or checksum mismatch
  kSchemaTooNew,        // written by a newer build than this one can use
  kIncompatibleSchema,  // not a safetymap database, or too old to use read-only
  kInternal,            // anything else (SQL errors, misuse): a bug
};

/// Stable lower-case name of a kind, for logs ("busy", "schema_too_new").
std::string_view to_string(ErrorKind kind);

class StorageError : public std::runtime_error {
 public:
  StorageError(ErrorKind kind, const std::string& message)
      : std::runtime_error(message), kind_(kind) {}

  ErrorKind kind() const noexcept { return kind_; }

 private:
  ErrorKind kind_;
};

}  // namespace safetymap::storage
