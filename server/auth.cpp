#include "server/auth.hpp"

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <iterator>
#include <span>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "server/method_registry.hpp"
#include "util/private_file.hpp"
#include "util/sha256.hpp"

namespace safetymap::server {
namespace {

constexpr std::size_t kMinTokenLength = 16;
constexpr std::size_t kMaxTokenLength = 4096;

// RFC 6750 b64token: 1*( ALPHA / DIGIT / "-" / "." / "_" / "~" / "+" / "/" ) *"="
bool is_b64token(std::string_view token) {
  std::size_t i = 0;
  auto body = [](unsigned char c) {
    return std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~' || c == '+' || c == '/';
  };
  while (i < token.size() && body(static_cast<unsigned char>(token[i]))) ++i;
  if (i == 0) return false;
  while (i < token.size() && token[i] == '=') ++i;
  return i == token.size();
}

std::string_view trim(std::string_view text) {
  const auto space = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  while (!text.empty() && space(text.front())) text.remove_prefix(1);
  while (!text.empty() && space(text.back())) text.remove_suffix(1);
  return text;
}

Role parse_role(std::string_view word, const std::string& where) {
  if (word == "admin") return Role::kAdmin;
  if (word == "reader") return Role::kReader;
  throw std::runtime_error(where + ": role '" + std::string(word) + "' must be admin or reader");
}

}  // namespace

const char* role_name(Role role) {
  return role == Role::kAdmin ? "admin" : "reader";
}

std::optional<Role> table_role(std::string_view method) {
  const MethodRow* row = find_method_row(method);
  if (!row) return std::nullopt;
  return row->role;
}

Role required_role(std::string_view method) {
  return table_role(method).value_or(Role::kAdmin);
}

void TokenTable::add(Role role, std::string_view token, const std::string& where) {
  if (!is_b64token(token) || token.size() > kMaxTokenLength) {
    throw std::runtime_error(
        where + ": a token must be letters, digits and -._~+/ (then any '='), at most " +
        std::to_string(kMaxTokenLength) + " characters");
  }
  if (token.size() < kMinTokenLength) {
    throw std::runtime_error(where + ": a token must have at least " +
                             std::to_string(kMinTokenLength) +
                             " characters (e.g. `openssl rand -hex 32`)");
  }
  Role existing = Role::kReader;
  const Digest digest = digest_of(token);
  if (find(digest, existing)) throw std::runtime_error(where + ": this token is given twice");
  entries_.push_back({digest, role});
}

TokenTable TokenTable::load(const std::string& tokens_file) {
  TokenTable table;
  if (!tokens_file.empty()) {
    std::istringstream lines(read_private_file(tokens_file, "--tokens-file '" + tokens_file + "'"));
    std::string line;
    for (int number = 1; std::getline(lines, line); ++number) {
      const std::string_view content = trim(line);
      if (content.empty() || content.front() == '#') continue;
      const std::string where =
          "--tokens-file '" + tokens_file + "' line " + std::to_string(number);
      const std::size_t gap = content.find_first_of(" \t");
      if (gap == std::string_view::npos)
        throw std::runtime_error(where + ": expected 'ROLE TOKEN'");
      const std::string_view token = trim(content.substr(gap));
      if (token.find_first_of(" \t") != std::string_view::npos) {
        throw std::runtime_error(where + ": expected 'ROLE TOKEN' (two words)");
      }
      table.add(parse_role(content.substr(0, gap), where), token, where);
    }
    if (!table.enabled()) {
      throw std::runtime_error("--tokens-file '" + tokens_file +
                               "': no token in it (lines 'admin TOKEN' or 'reader TOKEN')");
    }
  }
  for (const auto& [variable, role] :
       {std::pair{kAdminTokensEnv, Role::kAdmin}, std::pair{kReaderTokensEnv, Role::kReader}}) {
    const char* value = std::getenv(variable);
    const std::string_view list = trim(value ? value : "");
    for (std::size_t start = 0, index = 1; !list.empty(); ++index) {
      const std::size_t comma = list.find(',', start);
      table.add(role, trim(list.substr(start, comma - start)),
                std::string(variable) + " item " + std::to_string(index));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
  }
  return table;
}

std::size_t TokenTable::count(Role role) const {
  std::size_t n = 0;
  for (const Entry& e : entries_) n += e.role == role;
  return n;
}

TokenTable::Digest TokenTable::digest_of(std::string_view token) {
  Sha256 sha;
  return sha.update(token).finish();
}

bool TokenTable::find(const Digest& digest, Role& role) const {
  unsigned found = 0, admin = 0;
  for (const Entry& e : entries_) {
    unsigned diff = 0;
    for (std::size_t i = 0; i < digest.size(); ++i)
      diff |= static_cast<unsigned>(digest[i] ^ e.digest[i]);
    const unsigned match = 1u & ((diff - 1u) >> 8);  // 1 when diff == 0 (diff < 256)
    found |= match;
    admin |= match & static_cast<unsigned>(e.role == Role::kAdmin);
  }
  role = admin ? Role::kAdmin : Role::kReader;
  return found != 0;
}

namespace {
// "sha256:" and the first 12 hex digits (6 bytes) of the token's digest.
std::string token_id_of(const std::array<std::uint8_t, 32>& digest) {
  return "sha256:" + to_hex(std::span(digest).first<6>());
}
}  // namespace

grpc::Status TokenTable::authorize(
    const std::multimap<grpc::string_ref, grpc::string_ref>& metadata, std::string_view method,
    CallIdentity* identity) const {
  if (!enabled()) return grpc::Status::OK;
  const auto [first, last] = metadata.equal_range("authorization");
  if (first == last) {
    return {grpc::StatusCode::UNAUTHENTICATED,
            "missing credentials: send the metadata 'authorization: Bearer <token>'"};
  }
  if (std::next(first) != last) {
    return {grpc::StatusCode::UNAUTHENTICATED, "authorization: given more than once"};
  }
  const std::string_view value(first->second.data(), first->second.size());
  constexpr std::string_view kScheme = "bearer ";
  bool bearer = value.size() > kScheme.size();
  for (std::size_t i = 0; bearer && i < kScheme.size(); ++i) {
    bearer = std::tolower(static_cast<unsigned char>(value[i])) == kScheme[i];
  }
  if (!bearer)
    return {grpc::StatusCode::UNAUTHENTICATED, "authorization: expected 'Bearer <token>'"};
  Role role = Role::kReader;
  const Digest digest = digest_of(trim(value.substr(kScheme.size())));
  if (!find(digest, role)) {
    return {grpc::StatusCode::UNAUTHENTICATED,
            "authorization: the bearer token is not known to this server"};
  }
  if (identity) *identity = {role_name(role), token_id_of(digest)};
  const Role needed = required_role(method);
  if (needed == Role::kAdmin && role != Role::kAdmin) {
    return {grpc::StatusCode::PERMISSION_DENIED, std::string(method) +
                                                     " needs the admin role; the token has the " +
                                                     role_name(role) + " role"};
  }
  return grpc::Status::OK;
}

}  // namespace safetymap::server
