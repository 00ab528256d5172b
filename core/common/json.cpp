#include "core/common/json.hpp"

#include <cmath>
#include <set>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/common/number_text.hpp"

namespace safetymap {

namespace {

// nlohmann reads the number -0 as the integer 0; spelled -0.0 it stays minus zero (as strtod
// reads it, and as the 17-digit writer spells it: "-0").
std::string with_minus_zero_as_float(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    out += c;
    if (in_string) {
      if (c == '\\' && i + 1 < text.size()) {
        out += text[++i];
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '-' && i + 1 < text.size() && text[i + 1] == '0' &&
               (i + 2 == text.size() ||
                std::string_view("0123456789.eE").find(text[i + 2]) == std::string_view::npos)) {
      out += "0.0";
      ++i;
    }
  }
  return out;
}

}  // namespace

Json parse_json(std::string_view text, const std::string& what) {
  // nlohmann keeps the last of repeated keys; a repeated key is an error here (which one was
  // meant is unknowable). One set of seen keys per open object.
  std::vector<std::set<std::string>> seen;
  std::string repeated;
  const Json::parser_callback_t check_keys = [&](int /*depth*/, Json::parse_event_t event,
                                                 Json& parsed) {
    if (event == Json::parse_event_t::object_start) seen.emplace_back();
    if (event == Json::parse_event_t::object_end) seen.pop_back();
    if (event == Json::parse_event_t::key &&
        !seen.back().insert(parsed.get<std::string>()).second && repeated.empty()) {
      repeated = parsed.get<std::string>();
    }
    return true;
  };
  Json document;
  try {
    document = Json::parse(with_minus_zero_as_float(text), check_keys);
  } catch (const Json::parse_error& e) {
    // e.what() is "[json.exception.parse_error.101] parse error at line 1, column 5: ...".
    std::string reason = e.what();
    if (const auto at = reason.find("] "); at != std::string::npos) reason = reason.substr(at + 2);
    throw InvalidInput(what + ": " + reason);
  }
  if (!repeated.empty()) throw InvalidInput(what + ": duplicate key '" + repeated + "'");
  return document;
}

std::string json_string(std::string_view text, InvalidUtf8 invalid) {
  try {
    return Json(std::string(text))
        .dump(-1, ' ', false,
              invalid == InvalidUtf8::kReplace ? Json::error_handler_t::replace
                                               : Json::error_handler_t::strict);
  } catch (const Json::type_error&) {
    throw InvalidInput("text '" + std::string(text) + "' is not UTF-8, JSON cannot hold it");
  }
}

JsonWriter& JsonWriter::key(std::string_view name) {
  comma();
  out_ += json_string(name);
  out_ += ':';
  after_key_ = true;
  return *this;
}

JsonWriter& JsonWriter::value(double number) {
  comma();
  out_ += std::isfinite(number) ? number_text(number, digits_) : "null";
  return *this;
}

JsonWriter& JsonWriter::value(std::int64_t number) {
  comma();
  out_ += std::to_string(number);
  return *this;
}

JsonWriter& JsonWriter::value(std::uint64_t number) {
  comma();
  out_ += std::to_string(number);
  return *this;
}

JsonWriter& JsonWriter::value(bool flag) {
  comma();
  out_ += flag ? "true" : "false";
  return *this;
}

JsonWriter& JsonWriter::value(std::string_view text) {
  comma();
  out_ += json_string(text);
  return *this;
}

JsonWriter& JsonWriter::null() {
  comma();
  out_ += "null";
  return *this;
}

JsonWriter& JsonWriter::document(const Json& document) {
  switch (document.type()) {
    case Json::value_t::null:
      return null();
    case Json::value_t::boolean:
      return value(document.get<bool>());
    case Json::value_t::number_integer:
      return value(document.get<std::int64_t>());
    case Json::value_t::number_unsigned:
      return value(document.get<std::uint64_t>());
    case Json::value_t::number_float:
      return value(document.get<double>());
    case Json::value_t::string:
      return value(document.get_ref<const std::string&>());
    case Json::value_t::array:
      begin_array();
      for (const Json& item : document) this->document(item);
      return end_array();
    case Json::value_t::object:
      begin_object();
      for (const auto& [name, item] : document.items()) {
        key(name);
        this->document(item);
      }
      return end_object();
    default:
      throw std::logic_error("JsonWriter: a binary value has no JSON text");
  }
}

JsonWriter& JsonWriter::open(char bracket) {
  comma();
  out_ += bracket;
  first_.push_back(true);
  return *this;
}

JsonWriter& JsonWriter::close(char bracket) {
  if (line_break_) out_ += '\n';
  line_break_ = false;
  out_ += bracket;
  first_.pop_back();
  return *this;
}

void JsonWriter::comma() {
  if (after_key_) {
    after_key_ = false;
    return;
  }
  if (!first_.empty()) {
    if (!first_.back()) out_ += ',';
    first_.back() = false;
  }
  if (line_break_) out_ += '\n';
  line_break_ = false;
}

std::string json_text(const Json& document) {
  return JsonWriter().document(document).take();
}

}  // namespace safetymap
