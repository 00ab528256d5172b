#pragma once
// Command-line flags: --name value (or --name=value), repeatable where declared, and booleans.
#include <charconv>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/refine/refine.hpp"

namespace safetymap::client {

struct FlagSpec {
  std::string name;  // without the leading dashes
  bool takes_value = true;
  bool repeatable = false;
  std::string help;
};

class Args {
 public:
  /// Parses argv[first..]; throws UsageError naming an unknown flag or a missing value.
  Args(const std::vector<FlagSpec>& specs, int argc, char** argv, int first);

  bool has(const std::string& name) const { return values_.count(name) > 0; }
  std::optional<std::string> get(const std::string& name) const;
  std::string required(const std::string& name) const;
  std::vector<std::string> all(const std::string& name) const;

  std::optional<double> number(const std::string& name) const;
  /// parse_integer of the flag's value.
  template <typename Integer>
  std::optional<Integer> integer(const std::string& name, Integer min, Integer max) const;
  /// Comma-separated numbers, exactly `count` of them when count > 0.
  std::optional<Eigen::VectorXd> numbers(const std::string& name, int count = 0) const;

 private:
  std::map<std::string, std::vector<std::string>> values_;
};

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The text of the file a flag names (e.g. flag "--urdf"), at most max_bytes. Throws UsageError
/// "<flag>: cannot read '<path>': <reason>" for a missing or unreadable file, a directory, or a
/// file over max_bytes. Pipes (`--urdf <(xacro robot.xacro)`) are read like files.
std::string read_flag_file(const std::string& path, const std::string& flag,
                           std::size_t max_bytes = std::size_t{64} << 20);

/// Strict parse of "1.5,-2,3e-3" (every item a full finite-or-not number).
Eigen::VectorXd parse_numbers(const std::string& text, const std::string& what, int count = 0);
double parse_number(const std::string& text, const std::string& what);
/// The one integer parser of the CLI: decimal digits with an optional '-', nothing else, from
/// min to max (any integer type, so 64-bit seeds never pass through a double). Throws
/// UsageError naming `what` and the text as typed: "<what>: '<text>' is out of range; it must be
/// an integer from <min> to <max>" for a number outside, "... must be an integer ..." otherwise.
template <typename Integer>
Integer parse_integer(const std::string& text, const std::string& what, Integer min, Integer max) {
  Integer value{};
  const char* end = text.data() + text.size();
  const auto [stop, error] = std::from_chars(text.data(), end, value);
  const std::string range = "an integer from " + std::to_string(min) + " to " + std::to_string(max);
  const bool whole = !text.empty() && stop == end;
  const bool negative_digits = text.size() > 1 && text[0] == '-' &&
                               text.find_first_not_of("0123456789", 1) == std::string::npos;
  if ((whole && (error == std::errc::result_out_of_range ||
                 (error == std::errc() && (value < min || value > max)))) ||
      (negative_digits && error == std::errc::invalid_argument)) {  // below an unsigned range
    throw UsageError(what + ": '" + text + "' is out of range; it must be " + range);
  }
  if (!whole || error != std::errc())
    throw UsageError(what + ": '" + text + "' is not an integer; it must be " + range);
  return value;
}

template <typename Integer>
std::optional<Integer> Args::integer(const std::string& name, Integer min, Integer max) const {
  const auto value = get(name);
  if (!value) return std::nullopt;
  return parse_integer(*value, "--" + name, min, max);
}

/// --refine all|off|ID,ID,... and --refine-starts K (map builds and map lookups).
const std::vector<FlagSpec>& refine_flags();
/// Throws UsageError naming the flag and its value.
BuildRefinement refinement_from(const Args& args);

/// Usage text for a command's flags.
std::string usage(const std::string& command, const std::vector<FlagSpec>& specs);

}  // namespace safetymap::client
