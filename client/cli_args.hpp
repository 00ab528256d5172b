#pragma once
// Command-line flags: --name value (or --name=value), repeatable where declared, and booleans.
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/refine/refine.hpp"

namespace safetymap::client {

struct FlagSpec {
  std::string name;   // without the leading dashes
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
  /// Comma-separated numbers, exactly `count` of them when count > 0.
  std::optional<Eigen::VectorXd> numbers(const std::string& name, int count = 0) const;

 private:
  std::map<std::string, std::vector<std::string>> values_;
};

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Strict parse of "1.5,-2,3e-3" (every item a full finite-or-not number).
Eigen::VectorXd parse_numbers(const std::string& text, const std::string& what, int count = 0);
double parse_number(const std::string& text, const std::string& what);
/// Strict decimal integer from min to max, e.g. for --map; a value outside is refused naming
/// `what` and the text as typed ("--map: '9223372036854775808' is out of range; ...").
std::int64_t parse_integer(const std::string& text, const std::string& what, std::int64_t min,
                           std::int64_t max);
/// The same for a full unsigned 64-bit value (--seed).
std::uint64_t parse_unsigned(const std::string& text, const std::string& what);

/// --refine all|off|ID,ID,... and --refine-starts K (map builds and map lookups).
const std::vector<FlagSpec>& refine_flags();
/// Throws UsageError naming the flag and its value.
BuildRefinement refinement_from(const Args& args);

/// Usage text for a command's flags.
std::string usage(const std::string& command, const std::vector<FlagSpec>& specs);

}  // namespace safetymap::client
