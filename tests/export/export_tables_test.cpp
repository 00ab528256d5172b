// CSV and JSON exports: shape, RFC 4180 quoting, non-finite cells, exact number round trip,
// and independent JSON validation (a strict parser here and Python's json module).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>

#include <unistd.h>

#include "core/common/error.hpp"
#include "core/common/json.hpp"
#include "core/common/number_text.hpp"
#include "core/model/urdf_loader.hpp"
#include "export/csv_json.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::exporting {
namespace {

const Model& puma() {
  return testing::shipped_model("puma560");
}

const SafetyMap& small_map() {
  static const SafetyMap map = [] {
    MapParams params;
    params.samples = 2000;
    return build_map(puma(), params);
  }();
  return map;
}

// The paper's payload; the point of interest's name needs CSV quoting.
Payload paper_payload() {
  return testing::paper_payload("tool \"A\", tip");
}

const PayloadMapResult& payload_result() {
  static const PayloadMapResult result = [] {
    PayloadMapOptions options;
    options.velocities = true;
    options.iso.regions = {"chest", "face"};
    return apply_payload(puma(), small_map(), paper_payload(), options);
  }();
  return result;
}

// ---- A strict RFC 4180 reader: records of fields, and whether each field was quoted. --------
struct Csv {
  std::vector<std::vector<std::string>> records;
  int quoted_fields = 0;
};

Csv parse_csv(const std::string& text) {
  Csv csv;
  std::vector<std::string> record;
  std::string field;
  std::size_t i = 0;
  while (i < text.size()) {
    if (text[i] == '"') {  // quoted field
      ++csv.quoted_fields;
      ++i;
      for (;;) {
        if (i >= text.size()) throw std::runtime_error("unterminated quote");
        if (text[i] == '"') {
          if (i + 1 < text.size() && text[i + 1] == '"') {
            field += '"';
            i += 2;
            continue;
          }
          ++i;
          break;
        }
        field += text[i++];
      }
    } else {
      while (i < text.size() && text[i] != ',' && text[i] != '\r' && text[i] != '\n') {
        if (text[i] == '"') throw std::runtime_error("quote inside an unquoted field");
        field += text[i++];
      }
    }
    record.push_back(field);
    field.clear();
    if (i < text.size() && text[i] == ',') {
      ++i;
      continue;
    }
    if (text.compare(i, 2, "\r\n") != 0) throw std::runtime_error("record not ended by CRLF");
    i += 2;
    csv.records.push_back(std::move(record));
    record.clear();
  }
  return csv;
}

// ---- A strict JSON parser (RFC 8259): no NaN, no trailing commas, numbers kept as text. -----
struct Json {
  enum Kind { kNull, kBool, kNumber, kString, kArray, kObject } kind = kNull;
  bool boolean = false;
  std::string text;  // number literal or string value
  std::vector<Json> items;
  std::vector<std::string> keys;  // object member names, in order
  std::vector<Json> members;      // object member values (a pair with Json is incomplete here)
  double number() const { return std::strtod(text.c_str(), nullptr); }
};

class JsonParser {
 public:
  explicit JsonParser(const std::string& s) : s_(s) {}
  Json document() {
    Json v = value();
    space();
    if (i_ != s_.size()) fail("trailing characters");
    return v;
  }

 private:
  [[noreturn]] void fail(const std::string& why) {
    throw std::runtime_error("JSON at " + std::to_string(i_) + ": " + why);
  }
  void space() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\n' || s_[i_] == '\r' || s_[i_] == '\t'))
      ++i_;
  }
  bool digit() const { return i_ < s_.size() && s_[i_] >= '0' && s_[i_] <= '9'; }
  void literal(const char* word) {
    const std::string w = word;
    if (s_.compare(i_, w.size(), w) != 0) fail("expected " + w);
    i_ += w.size();
  }
  std::string string() {
    if (s_[i_] != '"') fail("expected a string");
    std::string out;
    for (++i_;; ++i_) {
      if (i_ >= s_.size()) fail("unterminated string");
      const char c = s_[i_];
      if (c == '"') break;
      if (static_cast<unsigned char>(c) < 0x20) fail("control character in a string");
      if (c != '\\') {
        out += c;
        continue;
      }
      const char e = s_[++i_];
      const std::string simple = "\"\\/bfnrt", meaning = "\"\\/\b\f\n\r\t";
      if (const auto at = simple.find(e); at != std::string::npos) {
        out += meaning[at];
      } else if (e == 'u') {
        out += static_cast<char>(std::stoi(s_.substr(i_ + 1, 4), nullptr, 16));  // ASCII only
        i_ += 4;
      } else {
        fail("bad escape");
      }
    }
    ++i_;
    return out;
  }
  Json value() {
    space();
    if (i_ >= s_.size()) fail("unexpected end");
    Json v;
    const char c = s_[i_];
    if (c == 'n') {
      literal("null");
    } else if (c == 't' || c == 'f') {
      v.kind = Json::kBool;
      v.boolean = c == 't';
      literal(c == 't' ? "true" : "false");
    } else if (c == '"') {
      v.kind = Json::kString;
      v.text = string();
    } else if (c == '[' || c == '{') {
      v.kind = c == '[' ? Json::kArray : Json::kObject;
      const char close = c == '[' ? ']' : '}';
      ++i_;
      space();
      if (s_[i_] == close) {
        ++i_;
        return v;
      }
      for (;;) {
        space();
        if (v.kind == Json::kObject) {
          std::string key = string();
          space();
          if (s_[i_++] != ':') fail("expected ':'");
          v.keys.push_back(std::move(key));
          v.members.push_back(value());
        } else {
          v.items.push_back(value());
        }
        space();
        if (s_[i_] == ',') {
          ++i_;
          continue;
        }
        if (s_[i_] != close) fail("expected ',' or a closing bracket");
        ++i_;
        return v;
      }
    } else {  // number: -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?
      v.kind = Json::kNumber;
      const std::size_t start = i_;
      if (s_[i_] == '-') ++i_;
      if (!digit()) fail("bad value");
      if (s_[i_] == '0') {
        ++i_;
      } else {
        while (digit()) ++i_;
      }
      if (i_ < s_.size() && s_[i_] == '.') {
        ++i_;
        if (!digit()) fail("digit expected after '.'");
        while (digit()) ++i_;
      }
      if (i_ < s_.size() && (s_[i_] == 'e' || s_[i_] == 'E')) {
        ++i_;
        if (s_[i_] == '+' || s_[i_] == '-') ++i_;
        if (!digit()) fail("digit expected in exponent");
        while (digit()) ++i_;
      }
      v.text = s_.substr(start, i_ - start);
    }
    return v;
  }
  const std::string& s_;
  std::size_t i_ = 0;
};

// Python's json with NaN/Infinity refused: an independent check of strict validity.
bool python_accepts(const std::string& json) {
  // ctest runs tests in parallel: one file per process.
  const std::string path = std::string(SAFETYMAP_BINARY_DIR) + "/export_test_table_" +
                           std::to_string(::getpid()) + ".json";
  std::ofstream(path) << json;
  const std::string command =
      "python3 -c \"import json,sys\n"
      "def bad(c): raise ValueError(c)\n"
      "json.load(open(sys.argv[1]), parse_constant=bad)\" " +
      path + " 2>&1";
  const int rc = std::system(command.c_str());
  std::remove(path.c_str());
  return rc == 0;
}

double cell(const std::string& field) {
  EXPECT_FALSE(field.empty());
  char* end = nullptr;
  const double v = std::strtod(field.c_str(), &end);
  EXPECT_EQ(*end, '\0') << field;
  return v;
}

std::size_t column(const std::vector<std::string>& header, const std::string& name) {
  const auto at = std::find(header.begin(), header.end(), name);
  EXPECT_NE(at, header.end()) << name;
  return static_cast<std::size_t>(at - header.begin());
}

// Compares the JSON document of `table` with its CSV, cell by cell (numbers exactly).
void expect_json_matches_csv(const Table& table) {
  const std::string json = to_string(table, Format::kJson);
  const Csv csv = parse_csv(to_string(table, Format::kCsv));
  const Json doc = JsonParser(json).document();
  ASSERT_EQ(doc.kind, Json::kObject);
  ASSERT_EQ(doc.members.size(), 3u);
  EXPECT_EQ(doc.keys[0], "table");
  EXPECT_EQ(doc.members[0].text, table.name);
  const Json& columns = doc.members[1];
  const Json& rows = doc.members[2];
  ASSERT_EQ(columns.items.size(), csv.records[0].size());
  for (std::size_t c = 0; c < columns.items.size(); ++c) {
    EXPECT_EQ(columns.items[c].text, csv.records[0][c]);
  }
  ASSERT_EQ(rows.items.size() + 1, csv.records.size());
  for (std::size_t r = 0; r < rows.items.size(); ++r) {
    const std::vector<std::string>& record = csv.records[r + 1];
    ASSERT_EQ(rows.items[r].items.size(), record.size());
    for (std::size_t c = 0; c < record.size(); ++c) {
      const Json& v = rows.items[r].items[c];
      switch (v.kind) {
        case Json::kNull:
          EXPECT_EQ(record[c], "");
          break;
        case Json::kBool:
          EXPECT_EQ(record[c], v.boolean ? "true" : "false");
          break;
        case Json::kString:
          EXPECT_EQ(record[c], v.text);
          break;
        case Json::kNumber:
          EXPECT_EQ(v.number(), cell(record[c]));
          break;
        default:
          ADD_FAILURE() << "nested value in a row";
      }
    }
  }
  EXPECT_TRUE(python_accepts(json));
}

TEST(ExportNumbers, ShortestRoundTripAndNonFinite) {
  for (double v : {0.1, 1.0 / 3.0, -0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
                   123456789.125, -2.5e-17, 1e21, 0.30000000000000004}) {
    const std::string s = number_text(v);
    EXPECT_EQ(std::strtod(s.c_str(), nullptr), v) << s;
    EXPECT_EQ(std::signbit(std::strtod(s.c_str(), nullptr)), std::signbit(v));
  }
  EXPECT_EQ(number_text(0.1), "0.1");
  EXPECT_EQ(number_text(2.0), "2");
  EXPECT_EQ(number_text(std::numeric_limits<double>::quiet_NaN()), "nan");
  EXPECT_EQ(number_text(std::numeric_limits<double>::infinity()), "inf");
  EXPECT_EQ(number_text(-std::numeric_limits<double>::infinity()), "-inf");
  EXPECT_EQ(csv_field("plain"), "plain");
  EXPECT_EQ(csv_field("a,b"), "\"a,b\"");
  EXPECT_EQ(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
  EXPECT_EQ(csv_field("two\nlines"), "\"two\nlines\"");
  EXPECT_EQ(json_string("a\"b\\c\n\x01"), "\"a\\\"b\\\\c\\n\\u0001\"");
}

// With digits, number_text is printf's %.<n>g byte for byte (the CLI's tables and the stored
// documents were written with snprintf before).
TEST(ExportNumbers, SignificantDigitsAreThoseOfPrintf) {
  for (double v : {0.1, 2.3, 1.0 / 3.0, -0.0, 5e-324, 1.7976931348623157e308, 123456789.125,
                   -2.5e-17, 1e21, 1e-5, 100000.0, 0.30000000000000004, 6.02214076e23}) {
    for (int digits : {4, 5, 17}) {
      char buffer[64];
      std::snprintf(buffer, sizeof(buffer), "%.*g", digits, v);
      EXPECT_EQ(number_text(v, digits), buffer) << v << " with " << digits << " digits";
    }
  }
  EXPECT_EQ(number_text(0.1, 17), "0.10000000000000001");
}

TEST(ExportTables, CuboidSummariesCsv) {
  const SafetyMap& map = small_map();
  IsoOptions iso;
  iso.regions = {"chest", "hand_fingers"};
  const Table table = cuboid_summary_table(map, iso);
  const Csv csv = parse_csv(to_string(table, Format::kCsv));
  const std::vector<std::string>& header = csv.records.at(0);
  EXPECT_EQ(header.size(), 15u + 15u + 2 * 9u);
  EXPECT_EQ(header[0], "cuboid_id");
  EXPECT_EQ(header[4], "min_x_m");
  EXPECT_EQ(header[15], "reflected_mass_kg_min");
  EXPECT_EQ(header[29], "omega_free_mps_max");
  EXPECT_EQ(header[30], "chest_permitted");
  EXPECT_EQ(header[31], "chest_binding");
  EXPECT_EQ(header[38], "chest_allowed_velocity_mps_max");
  EXPECT_EQ(header.back(), "hand_fingers_allowed_velocity_mps_max");
  ASSERT_EQ(csv.records.size(), 1 + map.cuboids.size() * 6);
  for (const auto& record : csv.records) ASSERT_EQ(record.size(), header.size());

  // Every figure equals the map's summaries and the ISO comparison, bit for bit.
  for (std::size_t r = 1; r < csv.records.size(); ++r) {
    const auto& record = csv.records[r];
    const int c = std::stoi(record[0]), d = std::stoi(record[column(header, "direction_index")]);
    EXPECT_EQ(c, static_cast<int>((r - 1) / 6));
    const Cuboid& cuboid = map.cuboids[static_cast<std::size_t>(c)];
    EXPECT_EQ(std::stoi(record[1]), cuboid.index.x());
    EXPECT_EQ(std::stoi(record[3]), cuboid.index.z());
    EXPECT_EQ(cell(record[column(header, "max_y_m")]), cuboid.bounds.max().y());
    EXPECT_EQ(cell(record[column(header, "direction_x")]),
              map.params.directions[static_cast<std::size_t>(d)].x());
    const DirectionSummary& s = map.summaries[r - 1];
    EXPECT_EQ(std::stoll(record[column(header, "count")]), s.count);
    EXPECT_EQ(cell(record[column(header, "reflected_mass_kg_median")]), s.reflected_mass_kg.median);
    EXPECT_EQ(cell(record[column(header, "omega_zero_mps_p05")]), s.omega_zero_mps.p05);
    EXPECT_EQ(cell(record[column(header, "omega_free_mps_p95")]), s.omega_free_mps.p95);
    if (r % 7 == 1) {
      const auto regions = map_iso_summaries(map, c, d, iso);
      EXPECT_EQ(cell(record[column(header, "hand_fingers_fraction_faster")]),
                regions[1].fraction_faster);
      EXPECT_EQ(cell(record[column(header, "chest_allowed_velocity_mps_median")]),
                regions[0].allowed_velocity_mps.median);
      EXPECT_EQ(record[column(header, "chest_permitted")], "true");
      EXPECT_EQ(record[column(header, "chest_binding")], "force");  // no contact: force only
    }
  }
  EXPECT_THROW(cuboid_summary_table(map, IsoOptions{{"elbowz"}, ContactType::kTransient}),
               InvalidInput);
}

TEST(ExportTables, NonFiniteIsEmptyInCsvAndNullInJson) {
  SafetyMap map = small_map();
  map.summaries[0].reflected_mass_kg.max = std::numeric_limits<double>::infinity();
  map.summaries[0].reflected_mass_kg.p95 = std::numeric_limits<double>::quiet_NaN();
  const Table table = cuboid_summary_table(map);
  const Csv csv = parse_csv(to_string(table, Format::kCsv));
  const auto& header = csv.records[0];
  EXPECT_EQ(csv.records[1][column(header, "reflected_mass_kg_max")], "");
  EXPECT_EQ(csv.records[1][column(header, "reflected_mass_kg_p95")], "");
  EXPECT_NE(csv.records[1][column(header, "reflected_mass_kg_median")], "");
  const Json doc = JsonParser(to_string(table, Format::kJson)).document();
  const Json& row = doc.members[2].items[0];
  EXPECT_EQ(row.items[column(header, "reflected_mass_kg_max")].kind, Json::kNull);
  EXPECT_EQ(row.items[column(header, "reflected_mass_kg_p95")].kind, Json::kNull);
  expect_json_matches_csv(table);
}

TEST(ExportTables, SamplesRoundTripExactly) {
  const SafetyMap& map = small_map();
  const Table table = sample_table(map, &puma());
  const std::string text = to_string(table, Format::kCsv);
  const Csv csv = parse_csv(text);
  const auto& header = csv.records[0];
  ASSERT_EQ(header.size(), 2u + 6u + 3u + 4u + 3u);
  EXPECT_EQ(header[2], "q0_rad");
  EXPECT_EQ(header[7], "q5_rad");
  EXPECT_EQ(header[8], "tip_x_m");
  EXPECT_EQ(header.back(), "omega_free_mps");
  ASSERT_EQ(csv.records.size(), 1 + static_cast<std::size_t>(map.size()) * 6);
  EXPECT_EQ(csv.quoted_fields, 0);
  std::size_t empty = 0;
  for (std::size_t r = 1; r < csv.records.size(); ++r) {
    const auto& f = csv.records[r];
    ASSERT_EQ(f.size(), header.size());
    const std::size_t k = (r - 1) / 6, at = r - 1;
    EXPECT_EQ(std::stoul(f[0]), k);
    EXPECT_EQ(std::stoi(f[1]), map.cuboid[k]);
    for (std::size_t j = 0; j < 6; ++j) EXPECT_EQ(cell(f[2 + j]), map.q[k * 6 + j]);
    EXPECT_EQ(cell(f[10]), map.X_WE[k].p.z());
    EXPECT_EQ(std::stoul(f[11]), at % 6);
    for (const auto& [name, values] : {std::pair{"reflected_mass_kg", &map.reflected_mass_kg},
                                       std::pair{"omega_zero_mps", &map.omega_zero_mps},
                                       std::pair{"omega_free_mps", &map.omega_free_mps}}) {
      const std::string& field = f[column(header, name)];
      if (std::isfinite((*values)[at])) {
        EXPECT_EQ(cell(field), (*values)[at]);
      } else {
        EXPECT_EQ(field, "");
        ++empty;
      }
    }
  }
  std::cout << "sample table: " << text.size() << " bytes, " << empty << " non-finite cells\n";
  EXPECT_EQ(sample_table(map).columns[2], "q0");  // without a model: no unit
  expect_json_matches_csv(table);
}

TEST(ExportTables, PayloadResultWithQuotedPointNames) {
  const SafetyMap& map = small_map();
  const PayloadMapResult& result = payload_result();
  const Table table = payload_table(map, result);
  const std::string text = to_string(table, Format::kCsv);
  EXPECT_NE(text.find(",\"tool \"\"A\"\", tip\","), std::string::npos);
  const Csv csv = parse_csv(text);
  const auto& header = csv.records[0];
  EXPECT_EQ(header.size(), 15u + 2u + 20u + 2 * 9u);
  EXPECT_EQ(header[15], "point");
  EXPECT_EQ(header[column(header, "face_permitted")], "face_permitted");
  ASSERT_EQ(csv.records.size(), 1 + result.cells.size() * 2);
  EXPECT_EQ(csv.quoted_fields, static_cast<int>(result.cells.size()));
  for (std::size_t r = 1; r < csv.records.size(); ++r) {
    const auto& f = csv.records[r];
    ASSERT_EQ(f.size(), header.size());
    const PayloadCell& c = result.cells[(r - 1) / 2];
    const PointSummary& p = c.points[(r - 1) % 2];
    EXPECT_EQ(f[column(header, "point")], p.name);
    EXPECT_EQ(std::stoi(f[0]), c.cuboid);
    EXPECT_EQ(std::stoll(f[column(header, "count")]), c.count);
    EXPECT_EQ(f[column(header, "has_velocities")], "true");
    EXPECT_EQ(cell(f[column(header, "reflected_mass_kg_median")]), p.reflected_mass_kg.median);
    EXPECT_EQ(cell(f[column(header, "lever_arm_mps_min")]), p.lever_arm_mps.min);
    EXPECT_EQ(cell(f[column(header, "chest_fraction_faster")]), p.regions[0].fraction_faster);
    EXPECT_EQ(f[column(header, "face_permitted")], "false");  // no transient face contact
    EXPECT_EQ(cell(f[column(header, "face_allowed_velocity_mps_max")]), 0.0);
  }
  expect_json_matches_csv(table);
  const Json doc = JsonParser(to_string(table, Format::kJson)).document();
  EXPECT_EQ(doc.members[2].items[1].items[15].text, "tool \"A\", tip");

  // Without velocities the velocity columns are empty; a cell outside the map is refused.
  PayloadMapOptions options;
  options.cuboids = {0, 1};
  const PayloadMapResult masses = apply_payload(puma(), map, paper_payload(), options);
  const Csv plain = parse_csv(to_string(payload_table(map, masses), Format::kCsv));
  EXPECT_EQ(plain.records[0].size(), 15u + 2u + 20u);
  EXPECT_EQ(plain.records[1][column(plain.records[0], "has_velocities")], "false");
  EXPECT_EQ(plain.records[1][column(plain.records[0], "omega_free_mps_median")], "");
  PayloadMapResult bad = masses;
  bad.cells[0].cuboid = 99999;
  EXPECT_THROW(payload_table(map, bad), InvalidInput);
}

TEST(ExportTables, EmptyTablesAreValid) {
  SafetyMap empty;
  const Table table = cuboid_summary_table(empty);
  EXPECT_EQ(to_string(table, Format::kCsv).find("\r\n"), to_string(table, Format::kCsv).size() - 2);
  EXPECT_TRUE(python_accepts(to_string(table, Format::kJson)));
  EXPECT_EQ(JsonParser(to_string(table, Format::kJson)).document().members[2].items.size(), 0u);
}

}  // namespace
}  // namespace safetymap::exporting
