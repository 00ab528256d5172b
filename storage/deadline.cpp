#include "storage/deadline.hpp"

#include <algorithm>

namespace safetymap::storage {
namespace {

thread_local std::optional<DatabaseDeadline::Clock::time_point> t_deadline;

}  // namespace

DatabaseDeadline::DatabaseDeadline(std::optional<Clock::time_point> deadline)
    : previous_(t_deadline) {
  if (deadline) t_deadline = previous_ ? std::min(*previous_, *deadline) : *deadline;
}

DatabaseDeadline::~DatabaseDeadline() {
  t_deadline = previous_;
}

std::optional<DatabaseDeadline::Clock::time_point> DatabaseDeadline::current() {
  return t_deadline;
}

}  // namespace safetymap::storage
