#include "cli/flags/cli_args.hpp"

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

namespace safetymap::client {

Args::Args(const std::vector<FlagSpec>& specs, int argc, char** argv, int first) {
  for (int i = first; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg.rfind("--", 0) != 0) throw UsageError("unexpected argument '" + arg + "'");
    std::string name = arg.substr(2);
    std::optional<std::string> inline_value;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      inline_value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    const FlagSpec* spec = nullptr;
    for (const FlagSpec& s : specs) {
      if (s.name == name) spec = &s;
    }
    if (!spec) throw UsageError("unknown flag --" + name);
    std::string value;
    if (spec->takes_value) {
      if (inline_value) {
        value = *inline_value;
      } else {
        if (i + 1 >= argc) throw UsageError("flag --" + name + " needs a value");
        value = argv[++i];
      }
    } else if (inline_value) {
      throw UsageError("flag --" + name + " takes no value");
    }
    auto& slot = values_[name];
    if (!slot.empty() && !spec->repeatable) throw UsageError("flag --" + name + " given twice");
    slot.push_back(value);
  }
}

std::optional<std::string> Args::get(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second.front();
}

std::string Args::required(const std::string& name) const {
  const auto value = get(name);
  if (!value) throw UsageError("flag --" + name + " is required");
  return *value;
}

std::vector<std::string> Args::all(const std::string& name) const {
  const auto it = values_.find(name);
  return it == values_.end() ? std::vector<std::string>{} : it->second;
}

std::optional<double> Args::number(const std::string& name) const {
  const auto value = get(name);
  if (!value) return std::nullopt;
  return parse_number(*value, "--" + name);
}

std::optional<Eigen::VectorXd> Args::numbers(const std::string& name, int count) const {
  const auto value = get(name);
  if (!value) return std::nullopt;
  return parse_numbers(*value, "--" + name, count);
}

std::string read_flag_file(const std::string& path, const std::string& flag,
                           std::size_t max_bytes) {
  const std::string who = flag + ": cannot read '" + path + "': ";
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) throw UsageError(who + "it is a directory");
  errno = 0;
  std::ifstream file(path, std::ios::binary);
  if (!file) throw UsageError(who + (errno ? std::strerror(errno) : "it cannot be opened"));
  std::string text;
  char buffer[1 << 16];
  try {
    while (file.read(buffer, sizeof(buffer)) || file.gcount() > 0) {
      text.append(buffer, static_cast<std::size_t>(file.gcount()));
      if (text.size() > max_bytes) {
        throw UsageError(who + "it is more than " + std::to_string(max_bytes) + " bytes");
      }
    }
  } catch (const std::ios_base::failure& e) {
    throw UsageError(who + e.what());
  }
  if (file.bad()) throw UsageError(who + "a read failed");
  return text;
}

double parse_number(const std::string& text, const std::string& what) {
  const char* start = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(start, &end);
  if (text.empty() || end != start + text.size() || errno == ERANGE) {
    throw UsageError(what + ": '" + text + "' is not a number");
  }
  return value;
}

Eigen::VectorXd parse_numbers(const std::string& text, const std::string& what, int count) {
  std::vector<double> items;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) {
    const auto begin = item.find_first_not_of(" \t");
    const auto end = item.find_last_not_of(" \t\r");
    item = begin == std::string::npos ? "" : item.substr(begin, end - begin + 1);
    items.push_back(parse_number(item, what));
  }
  if (!text.empty() && text.back() == ',')
    throw UsageError(what + ": '" + text + "' ends with ','");
  if (count > 0 && static_cast<int>(items.size()) != count) {
    throw UsageError(what + ": '" + text + "' must be " + std::to_string(count) +
                     " comma-separated numbers");
  }
  if (items.empty()) throw UsageError(what + ": no numbers given");
  return Eigen::Map<const Eigen::VectorXd>(items.data(), static_cast<Eigen::Index>(items.size()));
}

const std::vector<FlagSpec>& refine_flags() {
  static const std::vector<FlagSpec> list = {
      {"refine", true, false,
       "refine the sampled extremes with NLopt: all, off (default) or cuboid ids 3,7,..."},
      {"refine-starts", true, false, "starts per cuboid, direction and figure (default 4)"},
  };
  return list;
}

BuildRefinement refinement_from(const Args& args) {
  BuildRefinement out;
  const std::string mode = args.get("refine").value_or("off");
  if (mode == "all") {
    out.enabled = true;
  } else if (mode != "off") {
    out.enabled = true;
    std::stringstream items(mode);
    std::string item;
    while (std::getline(items, item, ',')) {
      try {
        out.cuboids.push_back(parse_integer(item, "--refine", 0, 1'000'000'000));
      } catch (const UsageError&) {
        throw UsageError("--refine: '" + mode + "' must be all, off or comma-separated cuboid ids");
      }
    }
    if (out.cuboids.empty() || mode.back() == ',') {
      throw UsageError("--refine: '" + mode + "' must be all, off or comma-separated cuboid ids");
    }
  }
  if (args.has("refine-starts") && !out.enabled) {
    throw UsageError("--refine-starts needs --refine all or cuboid ids");
  }
  if (const auto starts = args.integer("refine-starts", 1, kMaxRefineStarts)) out.starts = *starts;
  return out;
}

std::string usage(const std::string& command, const std::vector<FlagSpec>& specs) {
  std::string out = "usage: " + command + " [flags]\n";
  for (const FlagSpec& s : specs) {
    out +=
        "  --" + s.name + (s.takes_value ? " VALUE" : "") + (s.repeatable ? " (repeatable)" : "");
    out += "\n      " + s.help + "\n";
  }
  return out + "  --help\n      print this help and exit\n";
}

}  // namespace safetymap::client
