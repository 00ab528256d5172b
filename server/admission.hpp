#pragma once
// Admission of calls under the server's memory budget and per-caller limits.
//
// Every call reserves the memory it may need (its request, the worst case of its reply, its
// scratch space) before it runs, and keeps the reservation until gRPC is done with the call:
// queued calls, calls being computed and replies that a client has not read yet all count.
// The reservations of all calls stay under the budget for calls (--max-memory less the map
// cache); those of one caller under its share (--max-caller-memory).
// A call that does not fit is refused with RESOURCE_EXHAUSTED; nothing waits for memory.
// Calls that reserve more than kSmallCallBytes may use seven eighths of the budget for calls:
// the rest stays for small calls, so that short calls go on while large ones fill the budget.
// Streams (StreamSpeedLimit, BuildMap, ExportSamples) reserve from the large calls' share whatever
// their size: many small streams would otherwise fill the share kept for small calls.
//
// The caller is the token when tokens are on, otherwise the client's connection (its address
// and port).
#include <cstddef>
#include <map>
#include <mutex>
#include <string>

namespace safetymap::server {

struct AdmissionLimits {
  std::size_t call_bytes = std::size_t{2} << 30;    // every call's reservations together
  std::size_t caller_bytes = std::size_t{1} << 30;  // one caller's
};

class Admission {
 public:
  static constexpr std::size_t kSmallCallBytes = std::size_t{1} << 20;

  /// One call's hold on the budget, given back on destruction.
  class Ticket {
   public:
    Ticket() = default;
    Ticket(const Ticket&) = delete;
    Ticket& operator=(const Ticket&) = delete;
    ~Ticket() { close(); }

    /// Reserves `bytes` more for this call. Throws LimitExceeded naming what `describe()` returns
    /// (called only then), the figure and the limit that refuses it.
    template <typename Describe>
    void reserve(std::size_t bytes, const Describe& describe) {
      if (std::string refusal = try_reserve(bytes); !refusal.empty()) refuse(describe(), refusal);
    }
    void reserve(std::size_t bytes, const char* what) {
      reserve(bytes, [what] { return std::string(what); });
    }
    /// Gives back all but `bytes` of the reservation (no-op when it holds no more): a call that
    /// ends in an error keeps only its request's share, since it has no reply to hold.
    void shrink_to(std::size_t bytes);
    void close();
    /// From now on this ticket reserves from the large calls' share only (a stream's).
    void use_large_share() { large_share_ = true; }
    std::size_t bytes() const { return bytes_; }
    const std::string& caller() const { return caller_; }

   private:
    friend class Admission;
    // Empty when reserved, else why not.
    std::string try_reserve(std::size_t bytes);
    [[noreturn]] static void refuse(const std::string& what, const std::string& refusal);

    Admission* owner_ = nullptr;
    std::string caller_;
    std::size_t bytes_ = 0;
    bool large_share_ = false;
  };

  explicit Admission(AdmissionLimits limits) : limits_(limits) {}
  Admission(const Admission&) = delete;
  Admission& operator=(const Admission&) = delete;

  /// Binds a ticket to its caller (before any reservation).
  void open(Ticket& ticket, std::string caller);

  const AdmissionLimits& limits() const { return limits_; }
  /// Bytes reserved by every call now.
  std::size_t in_use() const;

 private:
  void drop_if_idle(std::map<std::string, std::size_t>::iterator it);

  AdmissionLimits limits_;
  mutable std::mutex mutex_;
  std::size_t in_use_ = 0;
  std::map<std::string, std::size_t> callers_;  // bytes reserved by each caller
};

/// "12.3 MiB": bytes for people.
std::string format_bytes(std::size_t bytes);

}  // namespace safetymap::server
