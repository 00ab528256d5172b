// Admission's accounting, in process: reservations, the per-caller share, the large-call
// reserve and giving memory back (shrink_to, close).
#include "server/admission.hpp"

#include <gtest/gtest.h>

#include "server/status.hpp"

namespace safetymap::server {
namespace {

constexpr std::size_t kMiB = std::size_t{1} << 20;

TEST(Admission, ShrinkToGivesBackAllButTheRequestsShare) {
  Admission admission({.call_bytes = 64 * kMiB, .caller_bytes = 32 * kMiB});
  Admission::Ticket first;
  admission.open(first, "caller-a");
  first.reserve(1000, "request");
  first.reserve(30 * kMiB, "reply");
  EXPECT_EQ(admission.in_use(), 1000 + 30 * kMiB);
  // The same caller cannot fit another 30 MiB until the first gives its reply back.
  Admission::Ticket second;
  admission.open(second, "caller-a");
  EXPECT_THROW(second.reserve(30 * kMiB, "reply"), LimitExceeded);
  first.shrink_to(1000);
  EXPECT_EQ(first.bytes(), 1000u);
  EXPECT_EQ(admission.in_use(), 1000u);
  second.reserve(30 * kMiB, "reply");
  // Shrinking to more than is held changes nothing.
  first.shrink_to(5000);
  EXPECT_EQ(first.bytes(), 1000u);
  first.close();
  second.close();
  EXPECT_EQ(admission.in_use(), 0u);
}

TEST(Admission, RefusalNamesTheCallTheFigureAndTheFlag) {
  Admission admission({.call_bytes = 64 * kMiB, .caller_bytes = 16 * kMiB});
  Admission::Ticket ticket;
  admission.open(ticket, "caller-b");
  try {
    ticket.reserve(20 * kMiB, [] { return std::string("UpdatePayload (3 cuboids)"); });
    FAIL() << "20 MiB fitted in a 16 MiB share";
  } catch (const LimitExceeded& e) {
    EXPECT_STREQ(
        e.what(),
        "UpdatePayload (3 cuboids) needs up to 20.0 MiB of memory; 0 bytes of the 16.0 MiB "
        "for one caller is in use (--max-caller-memory); retry later or ask for less");
  }
  EXPECT_EQ(ticket.bytes(), 0u);
  EXPECT_EQ(admission.in_use(), 0u);
}

TEST(Admission, LargeCallsLeaveTheLastEighthToSmallOnes) {
  Admission admission({.call_bytes = 64 * kMiB, .caller_bytes = 64 * kMiB});
  Admission::Ticket large, more_large, small;
  admission.open(large, "a");
  admission.open(more_large, "b");
  admission.open(small, "c");
  large.reserve(56 * kMiB, "large");  // exactly seven eighths
  EXPECT_THROW(more_large.reserve(2 * kMiB, "large"), LimitExceeded);
  small.reserve(kMiB, "small");
  EXPECT_EQ(admission.in_use(), 57 * kMiB);
}

// A stream's small reservations come from the large calls' share: streams cannot fill the last
// eighth kept for small calls.
TEST(Admission, StreamsReserveFromTheLargeCallsShare) {
  Admission admission({.call_bytes = 64 * kMiB, .caller_bytes = 64 * kMiB});
  Admission::Ticket large, stream, small;
  admission.open(large, "a");
  admission.open(stream, "b");
  admission.open(small, "c");
  large.reserve(56 * kMiB - 256 * 1024, "large");
  stream.use_large_share();
  stream.reserve(256 * 1024, "stream");  // the last of the seven eighths
  try {
    stream.reserve(256 * 1024, "StreamSpeedLimit's session");
    ADD_FAILURE() << "a stream took the small calls' share";
  } catch (const LimitExceeded& e) {
    EXPECT_NE(std::string(e.what()).find("of the 56.0 MiB for all large calls and streams"),
              std::string::npos)
        << e.what();
  }
  small.reserve(kMiB, "small");
  EXPECT_EQ(admission.in_use(), 57 * kMiB);
}

}  // namespace
}  // namespace safetymap::server
