#pragma once
// JSON: nlohmann::json reads every document and holds the stored ones; JsonWriter is the one
// writer of JSON text (CLI output, exports, stored documents), so every document spells strings
// and numbers the same way.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace safetymap {

/// A JSON document; object members keep the order they were added (and parsed) in.
using Json = nlohmann::ordered_json;

/// Parses a whole document. Throws InvalidInput("<what>: <reason>") for malformed JSON and for
/// an object that repeats a key.
Json parse_json(std::string_view text, const std::string& what);

enum class InvalidUtf8 {
  kReject,   // throw InvalidInput (documents that are read back: the text must survive)
  kReplace,  // U+FFFD for each invalid sequence (logs, which must never fail)
};

/// `text` as a JSON string literal: quote, backslash and control characters escaped, UTF-8 kept.
std::string json_string(std::string_view text, InvalidUtf8 invalid = InvalidUtf8::kReject);

/// A streaming JSON writer: commas are placed automatically; non-finite numbers become null.
/// Numbers have `significant_digits` digits (17 by default, so every double reads back exactly;
/// 0: the shortest text that reads back, see number_text).
class JsonWriter {
 public:
  explicit JsonWriter(int significant_digits = 17) : digits_(significant_digits) {}

  JsonWriter& begin_object() { return open('{'); }
  JsonWriter& end_object() { return close('}'); }
  JsonWriter& begin_array() { return open('['); }
  JsonWriter& end_array() { return close(']'); }
  JsonWriter& key(std::string_view name);

  JsonWriter& value(double number);
  JsonWriter& value(int number) { return value(static_cast<std::int64_t>(number)); }
  JsonWriter& value(unsigned number) { return value(static_cast<std::uint64_t>(number)); }
  JsonWriter& value(std::int64_t number);
  JsonWriter& value(std::uint64_t number);
  JsonWriter& value(long long number) { return value(static_cast<std::int64_t>(number)); }
  JsonWriter& value(unsigned long long number) { return value(static_cast<std::uint64_t>(number)); }
  JsonWriter& value(bool flag);
  JsonWriter& value(std::string_view text);
  JsonWriter& value(const char* text) { return value(std::string_view(text)); }
  JsonWriter& value(const std::string& text) { return value(std::string_view(text)); }
  /// A whole document, members in their order; integers exact, floats as value(double).
  JsonWriter& document(const Json& document);
  JsonWriter& null();

  template <typename Derived>
  JsonWriter& vector(const Eigen::MatrixBase<Derived>& v) {
    begin_array();
    for (Eigen::Index i = 0; i < v.size(); ++i) value(static_cast<double>(v(i)));
    return end_array();
  }
  /// Row-major nested arrays.
  template <typename Derived>
  JsonWriter& matrix(const Eigen::MatrixBase<Derived>& m) {
    begin_array();
    for (Eigen::Index r = 0; r < m.rows(); ++r) vector(m.row(r));
    return end_array();
  }

  /// Starts the next element (after its comma) or the closing bracket on a new line (layout
  /// only; exports put one row per line).
  JsonWriter& line_break() {
    line_break_ = true;
    return *this;
  }

  const std::string& str() const { return out_; }
  /// The text written so far, leaving the writer empty but in the same place (for streaming).
  std::string take() {
    std::string text;
    text.swap(out_);
    return text;
  }

 private:
  JsonWriter& open(char bracket);
  JsonWriter& close(char bracket);
  void comma();

  int digits_;
  std::string out_;
  std::vector<bool> first_;
  bool after_key_ = false;
  bool line_break_ = false;
};

/// The text of `document` as JsonWriter writes it (compact, 17 significant digits).
std::string json_text(const Json& document);

}  // namespace safetymap
