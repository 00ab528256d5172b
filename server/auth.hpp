#pragma once
// Bearer-token authentication with two roles (docs/security.md). A reader may query; an admin
// may also register, delete and build. Tokens come from a file of "ROLE TOKEN" lines
// (--tokens-file, which must not be accessible by group or others) and from the environment
// (SAFETYMAPD_ADMIN_TOKENS, SAFETYMAPD_READER_TOKENS: comma-separated). Only their SHA-256
// digests are kept, compared in constant time; no message ever contains a token. With no
// tokens configured every call is allowed.
#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <grpcpp/support/status.h>
#include <grpcpp/support/string_ref.h>

namespace safetymap::server {

enum class Role { kReader, kAdmin };

const char* role_name(Role role);

/// The role a SafetyMap method needs, from its row of the method registry
/// (server/method_registry.hpp): admin for RegisterRobot, DeleteRobot and BuildMap, reader for
/// the queries; admin for a name not in the registry (closed by default).
Role required_role(std::string_view method);

/// The role of a method's row in the method registry; unset for a name not in it.
std::optional<Role> table_role(std::string_view method);

/// Environment variables read by TokenTable::load.
inline constexpr const char* kAdminTokensEnv = "SAFETYMAPD_ADMIN_TOKENS";
inline constexpr const char* kReaderTokensEnv = "SAFETYMAPD_READER_TOKENS";

/// Who made a call, for the audit fields of the call log: never the token itself.
struct CallIdentity {
  std::string role;      // "admin", "reader", or "" when authentication is off or failed
  std::string token_id;  // "sha256:" + the first 12 hex digits of the token's SHA-256
                         // (`printf %s TOKEN | sha256sum | cut -c1-12`), or ""
};

class TokenTable {
 public:
  /// No tokens: authentication off.
  TokenTable() = default;

  /// The tokens of `tokens_file` (none when empty) and of the environment. Throws
  /// std::runtime_error naming the file, line or variable (never the token): a file readable
  /// by group or others, a bad line or role, a malformed, short or repeated token, or a file
  /// that holds no token at all.
  static TokenTable load(const std::string& tokens_file);

  /// Adds one token; `where` names its origin for errors. Throws std::runtime_error.
  void add(Role role, std::string_view token, const std::string& where);

  bool enabled() const { return !entries_.empty(); }
  std::size_t count(Role role) const;

  /// OK when authentication is off or the call's `authorization: Bearer <token>` metadata
  /// names a token whose role may call `method`; else UNAUTHENTICATED (missing, malformed or
  /// unknown token) or PERMISSION_DENIED (a reader calling an admin method).
  /// `identity`, when given, receives the caller's role and token id as soon as the token is
  /// known (also for PERMISSION_DENIED, so a refused admin call is attributed).
  grpc::Status authorize(const std::multimap<grpc::string_ref, grpc::string_ref>& metadata,
                         std::string_view method, CallIdentity* identity = nullptr) const;

 private:
  using Digest = std::array<std::uint8_t, 32>;
  struct Entry {
    Digest digest;
    Role role;
  };
  static Digest digest_of(std::string_view token);
  /// The role of a token's digest, looked up in time independent of the token and of the match.
  bool find(const Digest& digest, Role& role) const;

  std::vector<Entry> entries_;
};

}  // namespace safetymap::server
