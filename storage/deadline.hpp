#pragma once
// The time by which the database calls made on this thread must be answered: the deadline of
// the call being served, set by whoever runs it (the server, around each handler) for as long
// as a DatabaseDeadline lives. PostgreSQL bounds every wait by it (docs/storage.md, "Timeouts"),
// and reports a database that stops answering, and answers again, as a DatabaseStall.
#include <chrono>
#include <functional>
#include <optional>
#include <string>

namespace safetymap::storage {

class DatabaseDeadline {
 public:
  using Clock = std::chrono::steady_clock;

  /// From here until the destructor; inside another one, the earlier of the two holds.
  /// nullopt (a call without a deadline) keeps the enclosing one, if any.
  explicit DatabaseDeadline(std::optional<Clock::time_point> deadline);
  ~DatabaseDeadline();
  DatabaseDeadline(const DatabaseDeadline&) = delete;
  DatabaseDeadline& operator=(const DatabaseDeadline&) = delete;

  /// This thread's deadline; nullopt outside every scope.
  static std::optional<Clock::time_point> current();

 private:
  std::optional<Clock::time_point> previous_;
};

/// A database that stopped answering within a call's deadline (stalled), or that answers again.
struct DatabaseStall {
  bool stalled = true;
  std::string database;   // as errors name it: "PostgreSQL host H port P dbname D"
  std::string operation;  // stalled: the operation that waited in vain
  /// stalled: how long that operation went without an answer; answering again: how long the
  /// database was stalled (from the first unanswered request noticed).
  std::chrono::milliseconds duration{0};
};
/// Called once when a stall is noticed and once when the database answers again.
using StallObserver = std::function<void(const DatabaseStall&)>;

}  // namespace safetymap::storage
