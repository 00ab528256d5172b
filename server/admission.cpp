#include "server/admission.hpp"

#include <cstdio>

#include "server/status.hpp"

namespace safetymap::server {

void Admission::open(Ticket& ticket, std::string caller) {
  ticket.close();
  ticket.owner_ = this;
  ticket.caller_ = std::move(caller);
}

std::size_t Admission::in_use() const {
  std::lock_guard lock(mutex_);
  return in_use_;
}

void Admission::drop_if_idle(std::map<std::string, std::size_t>::iterator it) {
  if (it->second == 0) callers_.erase(it);
}

std::string Admission::Ticket::try_reserve(std::size_t bytes) {
  if (!owner_) throw std::logic_error("Admission::Ticket::reserve before open");
  Admission& a = *owner_;
  std::lock_guard lock(a.mutex_);
  std::size_t& caller = a.callers_[caller_];
  const AdmissionLimits& limits = a.limits_;
  const auto refusal = [&](std::size_t used, std::size_t limit, const char* whose,
                           const char* flag) {
    std::string text = " needs up to " + format_bytes(bytes) + " of memory; " + format_bytes(used) +
                       " of the " + format_bytes(limit) + " for " + whose + " is in use (" + flag +
                       "); retry later or ask for less";
    a.drop_if_idle(a.callers_.find(caller_));
    return text;
  };
  // Large calls and streams leave the last eighth of the budget to small calls (QueryPoint,
  // robot calls).
  const bool small = bytes <= kSmallCallBytes && !large_share_;
  const std::size_t limit = small ? limits.call_bytes : limits.call_bytes - limits.call_bytes / 8;
  if (bytes > limit - std::min(a.in_use_, limit)) {
    return refusal(a.in_use_, limit, small ? "all calls" : "all large calls and streams",
                   "--max-memory less --map-cache-bytes");
  }
  if (bytes > limits.caller_bytes - std::min(caller, limits.caller_bytes)) {
    return refusal(caller, limits.caller_bytes, "one caller", "--max-caller-memory");
  }
  a.in_use_ += bytes;
  caller += bytes;
  bytes_ += bytes;
  return {};
}

void Admission::Ticket::refuse(const std::string& what, const std::string& refusal) {
  throw LimitExceeded(what + refusal);
}

void Admission::Ticket::shrink_to(std::size_t bytes) {
  if (!owner_ || bytes_ <= bytes) return;
  const std::size_t given_back = bytes_ - bytes;
  Admission& a = *owner_;
  std::lock_guard lock(a.mutex_);
  a.in_use_ -= given_back;
  const auto it = a.callers_.find(caller_);
  it->second -= given_back;
  a.drop_if_idle(it);
  bytes_ = bytes;
}

void Admission::Ticket::close() {
  shrink_to(0);
  owner_ = nullptr;
}

std::string format_bytes(std::size_t bytes) {
  static const char* const units[] = {"bytes", "KiB", "MiB", "GiB", "TiB"};
  double value = static_cast<double>(bytes);
  int unit = 0;
  while (value >= 1024 && unit < 4) {
    value /= 1024;
    ++unit;
  }
  char text[48];
  if (unit == 0) {
    std::snprintf(text, sizeof text, "%zu bytes", bytes);
  } else {
    std::snprintf(text, sizeof text, "%.1f %s", value, units[unit]);
  }
  return text;
}

}  // namespace safetymap::server
