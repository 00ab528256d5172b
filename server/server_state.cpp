#include "server/server_state.hpp"

#include <vector>

namespace safetymap::server {

void ServerState::add_build(std::atomic<bool>* cancel) {
  std::lock_guard lock(builds_mutex_);
  builds_.insert(cancel);
  if (shutting_down) *cancel = true;
}

void ServerState::remove_build(std::atomic<bool>* cancel) {
  std::lock_guard lock(builds_mutex_);
  builds_.erase(cancel);
}

std::size_t ServerState::cancel_builds() {
  std::lock_guard lock(builds_mutex_);
  shutting_down = true;
  for (std::atomic<bool>* cancel : builds_) *cancel = true;
  return builds_.size();
}

std::string ServerState::open_stream(TrackedStream& stream, CallCanceller cancel,
                                     const std::string& connection, const std::string& caller) {
  std::lock_guard lock(streams_mutex_);
  std::size_t& of_caller = streams_per_caller_[caller];
  std::size_t& on_connection = streams_per_connection_[connection];
  std::string refusal;
  if (of_caller >= stream_limits.per_caller) {
    refusal = "this caller has " + std::to_string(of_caller) +
              " streams open already (--max-speed-limit-streams-per-caller); close one first";
  } else if (on_connection >= stream_limits.per_connection) {
    refusal = "this connection has " + std::to_string(on_connection) +
              " streams open already (--max-speed-limit-streams-per-connection); close one "
              "first, or open another connection";
  }
  if (!refusal.empty()) {
    if (of_caller == 0) streams_per_caller_.erase(caller);
    if (on_connection == 0) streams_per_connection_.erase(connection);
    return refusal;
  }
  ++of_caller;
  ++on_connection;
  stream.cancel_ = cancel;
  stream.caller_ = caller;
  stream.connection_ = connection;
  stream.opened_ = std::chrono::steady_clock::now();
  stream.tracked_ = true;
  stream.awaiting_first_ = true;
  streams_.insert(&stream);
  if (shutting_down) cancel();
  return {};
}

bool ServerState::first_message(TrackedStream& stream) {
  std::lock_guard lock(streams_mutex_);
  if (!stream.tracked_) return false;
  stream.awaiting_first_ = false;
  return true;
}

void ServerState::uncount(TrackedStream& stream) {
  const auto drop = [](std::map<std::string, std::size_t>& counts, const std::string& key) {
    const auto it = counts.find(key);
    if (--it->second == 0) counts.erase(it);
  };
  drop(streams_per_caller_, stream.caller_);
  drop(streams_per_connection_, stream.connection_);
  stream.tracked_ = false;
}

void ServerState::close_stream(TrackedStream& stream) {
  std::lock_guard lock(streams_mutex_);
  if (!stream.tracked_) return;
  streams_.erase(&stream);
  uncount(stream);
}

std::size_t ServerState::end_idle_streams() {
  const auto opened_before = std::chrono::steady_clock::now() -
                             std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                 std::chrono::duration<double>(stream_limits.idle_s));
  // Held while ending them: an OnDone on another thread waits in close_stream, so each stays
  // valid; each is uncounted before its end_idle, the last use of it here.
  std::lock_guard lock(streams_mutex_);
  std::vector<TrackedStream*> idle;
  for (TrackedStream* stream : streams_) {
    if (stream->awaiting_first_ && stream->opened_ < opened_before) idle.push_back(stream);
  }
  for (TrackedStream* stream : idle) {
    streams_.erase(stream);
    uncount(*stream);
  }
  for (TrackedStream* stream : idle) stream->end_idle();
  return idle.size();
}

std::size_t ServerState::cancel_streams() {
  // Held while cancelling, so that a stream's OnDone (which removes it first) waits.
  std::lock_guard lock(streams_mutex_);
  const std::vector<TrackedStream*> open(streams_.begin(), streams_.end());
  for (TrackedStream* stream : open) stream->cancel_();
  return open.size();
}

void UnsentReplies::add(Entry& entry, CallCanceller cancel) {
  entry.cancel = cancel;
  entry.since = std::chrono::steady_clock::now();
  std::lock_guard lock(mutex_);
  entry.prev = newest_;
  entry.next = nullptr;
  (newest_ ? newest_->next : oldest_) = &entry;
  newest_ = &entry;
  entry.linked = true;
  ++size_;
}

void UnsentReplies::unlink(Entry& entry) {
  (entry.prev ? entry.prev->next : oldest_) = entry.next;
  (entry.next ? entry.next->prev : newest_) = entry.prev;
  entry.linked = false;
  --size_;
}

void UnsentReplies::remove(Entry& entry) {
  std::lock_guard lock(mutex_);
  if (entry.linked) unlink(entry);
}

std::size_t UnsentReplies::cancel_older_than(std::chrono::steady_clock::duration age) {
  const auto before = std::chrono::steady_clock::now() - age;
  std::size_t cancelled = 0;
  // Held while cancelling: an OnDone on another thread waits in remove(), so the call stays
  // valid; each entry is unlinked before its TryCancel, the last use of it here.
  std::lock_guard lock(mutex_);
  while (oldest_ && oldest_->since < before) {
    Entry& entry = *oldest_;
    unlink(entry);
    entry.cancel();
    ++cancelled;
  }
  return cancelled;
}

std::size_t UnsentReplies::size() const {
  std::lock_guard lock(mutex_);
  return size_;
}

}  // namespace safetymap::server
