// The JSON documents the engine stores (map parameters, joint overrides) and reads (joint value
// files): the bytes of databases written before nlohmann read back and are written again
// identically (robot content hashes cover the override text), and every value round-trips
// exactly, 64-bit seeds included.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include <unistd.h>

#include "core/common/error.hpp"
#include "core/common/json.hpp"
#include "engine/map_params_json.hpp"
#include "engine/robot_source.hpp"
#include "engine/service.hpp"

namespace safetymap::engine {
namespace {

using ::testing::HasSubstr;

// The params_json writer of earlier releases (snprintf %.17g, members in this order), kept here
// as the reference that stored rows were written with.
std::string old_num(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.17g", v);
  return buffer;
}
std::string old_vec(const Vec3& v) {
  return "[" + old_num(v.x()) + "," + old_num(v.y()) + "," + old_num(v.z()) + "]";
}
std::string old_params_json(const MapParams& p, const BuildRefinement& refine) {
  std::string out = "{\"cuboid_side_m\":" + old_num(p.cuboid_side_m) +
                    ",\"samples\":" + std::to_string(p.samples) +
                    ",\"seed\":" + std::to_string(p.seed) +
                    ",\"reference_point_m\":" + old_vec(p.p_ER) + ",\"directions\":[";
  for (std::size_t d = 0; d < p.directions.size(); ++d)
    out += (d ? "," : "") + old_vec(p.directions[d]);
  out += "]";
  if (p.bounds) {
    out += ",\"bounds_min_m\":" + old_vec(p.bounds->min()) +
           ",\"bounds_max_m\":" + old_vec(p.bounds->max());
  }
  if (refine.enabled) {
    out += ",\"refine\":{\"starts\":" + std::to_string(refine.starts) + ",\"cuboids\":";
    if (refine.cuboids.empty()) {
      out += "\"all\"}";
    } else {
      out += "[";
      for (std::size_t i = 0; i < refine.cuboids.size(); ++i) {
        out += (i ? "," : "") + std::to_string(refine.cuboids[i]);
      }
      out += "]}";
    }
  }
  return out + "}";
}

void expect_same_params(const MapParams& a, const MapParams& b) {
  EXPECT_EQ(a.cuboid_side_m, b.cuboid_side_m);
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_EQ(a.seed, b.seed);
  EXPECT_EQ(a.p_ER, b.p_ER);
  ASSERT_EQ(a.directions.size(), b.directions.size());
  for (std::size_t d = 0; d < a.directions.size(); ++d) EXPECT_EQ(a.directions[d], b.directions[d]);
  ASSERT_EQ(a.bounds.has_value(), b.bounds.has_value());
  if (a.bounds) {
    EXPECT_EQ(a.bounds->min(), b.bounds->min());
    EXPECT_EQ(a.bounds->max(), b.bounds->max());
  }
}

TEST(StoredJson, MapParamsTextOfEarlierReleasesIsKeptByteForByte) {
  MapParams p;
  p.cuboid_side_m = 0.1;  // 0.10000000000000001: 17 digits
  p.samples = 123456;
  p.seed = 18446744073709551615ull;  // 2^64 - 1: no double holds it
  p.p_ER = Vec3(1.0 / 3.0, -0.0, 2.3);
  p.directions = {Vec3(1, 0, 0), Vec3(0.6, 0.8, 0), Vec3(-1e-300, 5e-324, 1.7976931348623157e308)};
  p.bounds = Eigen::AlignedBox3d(Vec3(-1, -1, -0.5), Vec3(1, 1, 1.5));
  BuildRefinement refine;
  refine.enabled = true;
  refine.starts = 3;
  refine.cuboids = {1, 4};
  const std::string text = map_params_json(p, refine);
  EXPECT_EQ(text, old_params_json(p, refine));
  EXPECT_EQ(text,
            "{\"cuboid_side_m\":0.10000000000000001,\"samples\":123456,"
            "\"seed\":18446744073709551615,"
            "\"reference_point_m\":[0.33333333333333331,-0,2.2999999999999998],"
            "\"directions\":[[1,0,0],[0.59999999999999998,0.80000000000000004,0],"
            "[-1e-300,4.9406564584124654e-324,1.7976931348623157e+308]],"
            "\"bounds_min_m\":[-1,-1,-0.5],\"bounds_max_m\":[1,1,1.5],"
            "\"refine\":{\"starts\":3,\"cuboids\":[1,4]}}");
  const StoredMapParams back = map_params_from_json(text);
  expect_same_params(back.params, p);
  EXPECT_EQ(back.refine, refine);
  EXPECT_TRUE(std::signbit(back.params.p_ER.y()));  // "-0" is minus zero, as strtod reads it
}

TEST(StoredJson, MapParamsRoundTripForRandomValuesAndSeedsAbove2To53) {
  std::mt19937_64 random(7);
  std::uniform_real_distribution<double> uniform(-2.0, 2.0);
  for (int trial = 0; trial < 200; ++trial) {
    MapParams p;
    p.cuboid_side_m = std::abs(uniform(random)) + 1e-3;
    p.samples = static_cast<std::int64_t>(random() % 2'000'000);
    // Every trial a seed above 2^53, where doubles skip odd integers.
    p.seed = (std::uint64_t{1} << 53) + 1 +
             random() % (std::numeric_limits<std::uint64_t>::max() - (std::uint64_t{1} << 53));
    p.p_ER = Vec3(uniform(random), uniform(random), uniform(random));
    p.directions.clear();
    for (int d = 0; d < 1 + trial % 5; ++d)
      p.directions.emplace_back(uniform(random), uniform(random), uniform(random));
    if (trial % 2)
      p.bounds = Eigen::AlignedBox3d(Vec3(-1, -2, -3) * uniform(random), Vec3(1, 2, 3));
    BuildRefinement refine;  // off, all cuboids or some
    if (trial % 3 != 0) {
      refine.enabled = true;
      refine.starts = 1 + trial % 64;
      if (trial % 3 == 2) refine.cuboids = {0, trial, 1'000'000'000};
    }
    const std::string text = map_params_json(p, refine);
    ASSERT_EQ(text, old_params_json(p, refine));
    const StoredMapParams back = map_params_from_json(text);
    expect_same_params(back.params, p);
    EXPECT_EQ(back.refine, refine);
    EXPECT_EQ(map_params_json(back.params, back.refine), text);
  }
  MapParams odd;
  odd.seed = (std::uint64_t{1} << 53) + 1;  // 9007199254740993 would read back as ...992
  EXPECT_EQ(map_params_from_json(map_params_json(odd)).params.seed, 9007199254740993ull);
}

TEST(StoredJson, MalformedMapParamsNameTheMember) {
  const std::string good = map_params_json(MapParams{});
  auto with = [&](const std::string& from, const std::string& to) {
    std::string text = good;
    text.replace(text.find(from), from.size(), to);
    return text;
  };
  auto message = [](const std::string& text) {
    try {
      map_params_from_json(text);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(with("\"seed\":1", "\"seed\":-1")),
            "params_json: seed must be a non-negative integer that fits, not -1");
  EXPECT_EQ(message(with("\"seed\":1", "\"seed\":1.5")),
            "params_json: seed must be a non-negative integer that fits, not 1.5");
  EXPECT_EQ(message(with("\"samples\":10000,", "")), "params_json: samples is missing");
  EXPECT_EQ(message(with("\"reference_point_m\":[0,0,0]", "\"reference_point_m\":[0,0]")),
            "params_json: reference_point_m must be [x, y, z], not [0,0]");
  EXPECT_EQ(message(with("\"directions\":[[1,0,0]", "\"directions\":[[\"x\",0,0]")),
            "params_json: directions[0][0] must be a number, not \"x\"");
  EXPECT_THAT(message(good.substr(0, 20)),
              HasSubstr("params_json: parse error at line 1, column 21"));
  EXPECT_EQ(message(with("\"samples\":10000", "\"samples\":10000,\"samples\":3")),
            "params_json: duplicate key 'samples'");
}

TEST(StoredJson, OverridesTextOfEarlierReleasesIsKeptByteForByte) {
  std::map<std::string, JointOverride> overrides;
  overrides["joint2"].armature = 2.3;
  overrides["joint1"].velocity_limit = 1.0;
  overrides["a \"quoted\" \\ joint"].armature = 0.1;
  overrides["a \"quoted\" \\ joint"].velocity_limit = 1e-7;
  overrides["unused"];  // neither value: not stored
  const std::string text = Service::overrides_json(overrides);
  EXPECT_EQ(text,
            "{\"a \\\"quoted\\\" \\\\ joint\":{\"armature\":0.10000000000000001,"
            "\"velocity_limit\":9.9999999999999995e-08},\"joint1\":{\"velocity_limit\":1},"
            "\"joint2\":{\"armature\":2.2999999999999998}}");
  const auto back = Service::parse_overrides_json(text);
  ASSERT_EQ(back.size(), 3u);
  EXPECT_EQ(back.at("joint2").armature, 2.3);
  EXPECT_EQ(back.at("joint1").velocity_limit, 1.0);
  EXPECT_FALSE(back.at("joint1").armature.has_value());
  EXPECT_EQ(back.at("a \"quoted\" \\ joint").velocity_limit, 1e-7);
  EXPECT_EQ(Service::overrides_json(back), text);
  EXPECT_EQ(Service::overrides_json({}), "{}");
  EXPECT_TRUE(Service::parse_overrides_json("").empty());
}

TEST(StoredJson, TextThatIsNotUtf8IsRefusedOrReplacedNeverWrittenRaw) {
  EXPECT_EQ(json_string("j\xc3\xa9 \"1\"\n"), "\"j\xc3\xa9 \\\"1\\\"\\n\"");
  EXPECT_THAT([] { json_string("joint\xff"); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr("is not UTF-8")));
  EXPECT_EQ(json_string("joint\xff", InvalidUtf8::kReplace), "\"joint\xef\xbf\xbd\"");
  std::map<std::string, JointOverride> overrides;
  overrides["joint\xff"].armature = 1;
  EXPECT_THROW(Service::overrides_json(overrides), InvalidInput);
}

TEST(StoredJson, JointValueFilesAreFlatObjectsOfNumbers) {
  const std::string path =
      ::testing::TempDir() + "joint_values_" + std::to_string(getpid()) + ".json";
  auto read = [&](const std::string& text) {
    std::ofstream(path) << text;
    return read_joint_values_json(path);
  };
  auto message = [&](const std::string& text) {
    try {
      read(text);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const auto values = read("{\n  \"joint1\": 0.784029968642, \"j\\u00e9\": 2e-3\n}\n");
  ASSERT_EQ(values.size(), 2u);
  EXPECT_EQ(values.at("joint1"), 0.784029968642);
  EXPECT_EQ(values.at("j\xc3\xa9"), 2e-3);
  EXPECT_TRUE(read("{}").empty());
  const std::string expected = " (expected a flat JSON object of joint names to numbers)";
  EXPECT_EQ(message("{\"joint1\": \"fast\"}"),
            "'" + path + "': 'joint1' is \"fast\", not a number" + expected);
  EXPECT_EQ(message("[1, 2]"), "'" + path + "': not an object" + expected);
  EXPECT_EQ(message("{\"a\": 1, \"a\": 2}"), "'" + path + "': duplicate key 'a'" + expected);
  EXPECT_THAT(message("{\"a\": 1,"), HasSubstr("'" + path + "': parse error at line 1"));
  std::filesystem::remove(path);
  EXPECT_THAT([&] { read_joint_values_json(path); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr("cannot read '" + path + "'")));
}

}  // namespace
}  // namespace safetymap::engine
