#include "engine/names.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <tuple>

#include "core/common/error.hpp"
#include "core/common/utf8.hpp"

namespace safetymap::engine {
namespace {

bool is_control(char32_t c) {
  return c < 0x20 || c == 0x7F || (c >= 0x80 && c <= 0x9F) || c == 0x2028 || c == 0x2029;
}

// Invisible characters that change how text around them is shown (Unicode category Cf):
// bidirectional embeddings, overrides, isolates and marks, zero-width characters, tags.
bool is_format(char32_t c) {
  return c == 0x00AD || c == 0x061C || c == 0x180E || (c >= 0x200B && c <= 0x200F) ||
         (c >= 0x202A && c <= 0x202E) || (c >= 0x2060 && c <= 0x2064) ||
         (c >= 0x2066 && c <= 0x206F) || c == 0xFEFF || (c >= 0xFFF9 && c <= 0xFFFB) ||
         c == 0xE0001 || (c >= 0xE0020 && c <= 0xE007F);
}

bool is_space(char32_t c) {
  return c == 0x20 || c == 0xA0 || c == 0x1680 || (c >= 0x2000 && c <= 0x200A) || c == 0x202F ||
         c == 0x205F || c == 0x3000;
}

std::string code_point_name(char32_t c) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "U+%04X", static_cast<unsigned>(c));
  return buffer;
}

void append_escape(std::string& out, char32_t c) {
  switch (c) {
    case '\n':
      out += "\\n";
      return;
    case '\r':
      out += "\\r";
      return;
    case '\t':
      out += "\\t";
      return;
    default:
      break;
  }
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "\\u{%04X}", static_cast<unsigned>(c));
  out += buffer;
}

// The escaping of quoted_text() and bounded_message(); `quotes` also escapes backslash and '.
std::string escaped(std::string_view text, bool quotes) {
  std::string out;
  out.reserve(text.size() + 2);
  for (std::size_t at = 0; at < text.size();) {
    const Utf8CodePoint cp = decode_utf8(text, at);
    if (cp.bytes == 0) {
      char buffer[8];
      std::snprintf(buffer, sizeof(buffer), "\\x%02X", static_cast<unsigned char>(text[at]));
      out += buffer;
      ++at;
      continue;
    }
    if (is_control(cp.value) || is_format(cp.value)) {
      append_escape(out, cp.value);
    } else if (quotes && (cp.value == '\\' || cp.value == '\'')) {
      out += '\\';
      out += static_cast<char>(cp.value);
    } else {
      out.append(text.substr(at, cp.bytes));
    }
    at += cp.bytes;
  }
  return out;
}

// The optimal string alignment distance (edits: insert, delete, substitute, swap neighbours)
// when it is at most `limit`; nullopt when it is more. Only the band |i - j| <= limit is filled.
std::optional<std::size_t> distance_within(std::string_view a, std::string_view b,
                                           std::size_t limit) {
  const std::size_t n = a.size(), m = b.size();
  if ((n > m ? n - m : m - n) > limit) return std::nullopt;
  const std::size_t far = limit + 1;
  std::vector<std::size_t> before(m + 1, far), previous(m + 1, far), current(m + 1, far);
  for (std::size_t j = 0; j <= std::min(m, limit); ++j) previous[j] = j;
  for (std::size_t i = 1; i <= n; ++i) {
    std::fill(current.begin(), current.end(), far);
    const std::size_t from = i > limit ? i - limit : 0, to = std::min(m, i + limit);
    if (from == 0) current[0] = i;
    std::size_t row_best = far;
    for (std::size_t j = std::max<std::size_t>(from, 1); j <= to; ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      std::size_t d = std::min({previous[j] + 1, current[j - 1] + 1, previous[j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d = std::min(d, before[j - 2] + 1);
      current[j] = std::min(d, far);
      row_best = std::min(row_best, current[j]);
    }
    if (from == 0) row_best = std::min(row_best, current[0]);
    if (row_best > limit) return std::nullopt;
    std::swap(before, previous);
    std::swap(previous, current);
  }
  if (previous[m] > limit) return std::nullopt;
  return previous[m];
}

}  // namespace

std::string case_folded(std::string_view text) {
  std::string out(text);
  for (char& c : out) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

std::string quoted_text(std::string_view text) {
  return "'" + escaped(text, true) + "'";
}

std::string bounded_message(std::string_view text, std::size_t max_bytes) {
  std::string out = escaped(text, false);
  if (out.size() <= max_bytes) return out;
  const std::size_t total = out.size();
  // The marker's length does not depend on where the cut lands by more than a digit or two.
  std::size_t keep = max_bytes - std::min<std::size_t>(max_bytes, 32);
  while (keep > 0 && (static_cast<unsigned char>(out[keep]) & 0xC0) == 0x80) --keep;
  out.resize(keep);
  out += "... (" + std::to_string(total - keep) + " bytes cut)";
  return out;
}

std::string robot_name_problem(std::string_view name, std::size_t max_bytes) {
  if (name.empty()) return "name: a robot needs a name";
  const auto problem = [&](const std::string& reason) {
    return "name " + quoted_text(name) + ": " + reason;
  };
  if (name.size() > max_bytes) {
    return problem(std::to_string(name.size()) + " bytes, more than the limit " +
                   std::to_string(max_bytes));
  }
  std::optional<char32_t> first, last;
  bool digits_only = true;
  for (std::size_t at = 0; at < name.size();) {
    const Utf8CodePoint cp = decode_utf8(name, at);
    if (cp.bytes == 0) return problem("not valid UTF-8 (byte " + std::to_string(at) + ")");
    if (is_control(cp.value)) {
      return problem("contains the control character " + code_point_name(cp.value) + " (byte " +
                     std::to_string(at) + ")");
    }
    if (is_format(cp.value)) {
      return problem("contains the invisible format or bidirectional character " +
                     code_point_name(cp.value) + " (byte " + std::to_string(at) + ")");
    }
    if (!first) first = cp.value;
    last = cp.value;
    digits_only = digits_only && cp.value >= '0' && cp.value <= '9';
    at += cp.bytes;
  }
  if (is_space(*first)) return problem("starts with whitespace");
  if (is_space(*last)) return problem("ends with whitespace");
  if (digits_only) return problem("is all digits; names must not look like ids");
  return {};
}

void check_robot_name(std::string_view name, std::size_t max_bytes) {
  if (std::string problem = robot_name_problem(name, max_bytes); !problem.empty()) {
    throw InvalidInput(problem);
  }
}

std::vector<std::string> close_names(std::string_view wanted, const std::vector<std::string>& known,
                                     std::size_t count) {
  const std::string key = case_folded(wanted);
  // A few edits for long names, one for short ones; none for a name of one or two bytes.
  const std::size_t limit = std::min<std::size_t>(3, key.size() / 3);
  // (kind, distance, position): same but for case, then a few edits, then starting with it.
  std::vector<std::tuple<int, std::size_t, std::size_t>> found;
  for (std::size_t i = 0; i < known.size(); ++i) {
    if (known[i] == wanted) continue;
    const std::string other = case_folded(known[i]);
    if (other == key) {
      found.emplace_back(0, 0, i);
    } else if (const auto d = distance_within(key, other, limit)) {
      found.emplace_back(1, *d, i);
    } else if (!key.empty() && other.starts_with(key)) {
      found.emplace_back(2, other.size() - key.size(), i);
    }
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> out;
  for (std::size_t i = 0; i < found.size() && i < count; ++i)
    out.push_back(known[std::get<2>(found[i])]);
  return out;
}

}  // namespace safetymap::engine
