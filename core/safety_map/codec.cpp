#include "core/safety_map/codec.hpp"

#include <algorithm>
#include <bit>
#include <cstring>

#include "core/common/error.hpp"

namespace safetymap {
namespace {

class Writer {
 public:
  void tag(const char* four) { out_.append(four, 4); }
  void u8(std::uint8_t v) { out_.push_back(static_cast<char>(v)); }
  void u32(std::uint32_t v) { put(v, 4); }
  void u64(std::uint64_t v) { put(v, 8); }
  void i64(std::int64_t v) { put(static_cast<std::uint64_t>(v), 8); }
  void f64(double v) { put(std::bit_cast<std::uint64_t>(v), 8); }
  std::string take() { return std::move(out_); }
  void reserve(std::size_t n) { out_.reserve(n); }

 private:
  void put(std::uint64_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  }
  std::string out_;
};

class Reader {
 public:
  Reader(const std::string& bytes, const char* what) : bytes_(bytes), what_(what) {}
  void tag(const char* four) {
    need(4);
    if (std::memcmp(bytes_.data() + at_, four, 4) != 0) fail("bad tag");
    at_ += 4;
  }
  std::uint8_t u8() { return static_cast<std::uint8_t>(get(1)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(get(4)); }
  std::uint64_t u64() { return get(8); }
  std::int64_t i64() { return static_cast<std::int64_t>(get(8)); }
  double f64() { return std::bit_cast<double>(get(8)); }
  void finish() const {
    if (at_ != bytes_.size()) fail("trailing bytes");
  }
  [[noreturn]] void fail(const std::string& why) const {
    throw InvalidInput(std::string(what_) + ": " + why + " at byte " + std::to_string(at_) +
                       " of " + std::to_string(bytes_.size()));
  }

 private:
  void need(std::size_t n) const {
    if (at_ + n > bytes_.size()) fail("truncated");
  }
  std::uint64_t get(int n) {
    need(static_cast<std::size_t>(n));
    std::uint64_t v = 0;
    for (int i = 0; i < n; ++i) {
      v |= static_cast<std::uint64_t>(static_cast<unsigned char>(bytes_[at_ + i])) << (8 * i);
    }
    at_ += static_cast<std::size_t>(n);
    return v;
  }
  const std::string& bytes_;
  const char* what_;
  std::size_t at_ = 0;
};

}  // namespace

std::size_t encoded_sample_bytes(int dof, int directions) {
  return 8u * static_cast<std::size_t>(dof + 21 + 9 + 3 + 3 * directions);
}

std::string encode_params(const MapParams& p, int dof) {
  Writer w;
  w.tag("SMP1");
  w.u32(static_cast<std::uint32_t>(dof));
  w.f64(p.cuboid_side_m);
  w.i64(p.samples);
  w.u64(p.seed);
  for (int i = 0; i < 3; ++i) w.f64(p.p_ER[i]);
  w.u8(p.bounds ? 1 : 0);
  for (int i = 0; i < 3; ++i) w.f64(p.bounds ? p.bounds->min()[i] : 0.0);
  for (int i = 0; i < 3; ++i) w.f64(p.bounds ? p.bounds->max()[i] : 0.0);
  w.u32(static_cast<std::uint32_t>(p.directions.size()));
  for (const Vec3& u : p.directions) {
    for (int i = 0; i < 3; ++i) w.f64(u[i]);
  }
  return w.take();
}

MapParams decode_params(const std::string& bytes, int& dof) {
  Reader r(bytes, "map parameters");
  r.tag("SMP1");
  MapParams p;
  dof = static_cast<int>(r.u32());
  p.cuboid_side_m = r.f64();
  p.samples = r.i64();
  p.seed = r.u64();
  for (int i = 0; i < 3; ++i) p.p_ER[i] = r.f64();
  const bool has_bounds = r.u8() != 0;
  Vec3 lo, hi;
  for (int i = 0; i < 3; ++i) lo[i] = r.f64();
  for (int i = 0; i < 3; ++i) hi[i] = r.f64();
  if (has_bounds) p.bounds = Eigen::AlignedBox3d(lo, hi);
  const std::uint32_t D = r.u32();
  if (D > 1024) r.fail("implausible direction count " + std::to_string(D));
  p.directions.resize(D);
  for (Vec3& u : p.directions) {
    for (int i = 0; i < 3; ++i) u[i] = r.f64();
  }
  r.finish();
  return p;
}

std::vector<std::string> encode_samples(const SafetyMap& map, int samples_per_block) {
  const int n = map.dof;
  const int D = map.num_directions();
  std::vector<std::string> blocks;
  for (std::int64_t first = 0; first < map.size(); first += samples_per_block) {
    const std::int64_t count = std::min<std::int64_t>(samples_per_block, map.size() - first);
    Writer w;
    w.reserve(16 + static_cast<std::size_t>(count) * encoded_sample_bytes(n, D));
    w.tag("SMS1");
    w.u32(static_cast<std::uint32_t>(n));
    w.u32(static_cast<std::uint32_t>(D));
    w.u32(static_cast<std::uint32_t>(count));
    for (std::int64_t k = first; k < first + count; ++k) {
      for (int i = 0; i < n; ++i) w.f64(map.q[static_cast<std::size_t>(k * n + i)]);
      const Mat6& K_pseudo = map.K_pseudo[static_cast<std::size_t>(k)];
      for (int a = 0; a < 6; ++a) {
        for (int b = a; b < 6; ++b) w.f64(K_pseudo(a, b));
      }
      const Pose& T = map.X_WE[static_cast<std::size_t>(k)];
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) w.f64(T.R(a, b));
      }
      for (int a = 0; a < 3; ++a) w.f64(T.p[a]);
      for (int d = 0; d < D; ++d) {
        const std::size_t at = static_cast<std::size_t>(k * D + d);
        w.f64(map.reflected_mass_kg[at]);
        w.f64(map.omega_zero_mps[at]);
        w.f64(map.omega_free_mps[at]);
      }
    }
    blocks.push_back(w.take());
  }
  return blocks;
}

namespace {

// Room for every sample of `blocks` at once, from the counts in their headers (the decoding
// checks each header and reports what is wrong), so that a large map is decoded without
// regrowing its arrays.
void reserve_samples(const std::vector<std::string>& blocks, SafetyMap& map) {
  std::size_t total = 0;
  for (const std::string& block : blocks) {
    if (block.size() < 16 || std::memcmp(block.data(), "SMS1", 4) != 0) return;  // reported below
    Reader header(block, "sample block");
    header.u32();  // the tag
    header.u32();  // joints
    header.u32();  // directions
    total += header.u32();
  }
  const std::size_t n = static_cast<std::size_t>(map.dof);
  const std::size_t D = static_cast<std::size_t>(map.num_directions());
  // Bounded by the bytes the blocks hold: a corrupt count cannot reserve more than they could.
  std::size_t bytes = 0;
  for (const std::string& block : blocks) bytes += block.size();
  if (total > bytes / encoded_sample_bytes(map.dof, map.num_directions())) return;
  map.q.reserve(total * n);
  map.K_pseudo.reserve(total);
  map.X_WE.reserve(total);
  map.reflected_mass_kg.reserve(total * D);
  map.omega_zero_mps.reserve(total * D);
  map.omega_free_mps.reserve(total * D);
}

}  // namespace

void decode_samples(const std::vector<std::string>& blocks, SafetyMap& map) {
  const int n = map.dof;
  const int D = map.num_directions();
  map.q.clear();
  map.K_pseudo.clear();
  map.X_WE.clear();
  map.reflected_mass_kg.clear();
  map.omega_zero_mps.clear();
  map.omega_free_mps.clear();
  reserve_samples(blocks, map);
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    const std::string what = "sample block " + std::to_string(b);
    Reader r(blocks[b], what.c_str());
    r.tag("SMS1");
    if (static_cast<int>(r.u32()) != n) r.fail("joint count differs from the map's");
    if (static_cast<int>(r.u32()) != D) r.fail("direction count differs from the map's");
    const std::uint32_t count = r.u32();
    if (blocks[b].size() != 16 + count * encoded_sample_bytes(n, D)) r.fail("size mismatch");
    for (std::uint32_t s = 0; s < count; ++s) {
      for (int i = 0; i < n; ++i) map.q.push_back(r.f64());
      Mat6 K_pseudo;
      for (int a = 0; a < 6; ++a) {
        for (int c = a; c < 6; ++c) K_pseudo(a, c) = K_pseudo(c, a) = r.f64();
      }
      map.K_pseudo.push_back(K_pseudo);
      Pose T;
      for (int a = 0; a < 3; ++a) {
        for (int c = 0; c < 3; ++c) T.R(a, c) = r.f64();
      }
      for (int a = 0; a < 3; ++a) T.p[a] = r.f64();
      map.X_WE.push_back(T);
      for (int d = 0; d < D; ++d) {
        map.reflected_mass_kg.push_back(r.f64());
        map.omega_zero_mps.push_back(r.f64());
        map.omega_free_mps.push_back(r.f64());
      }
    }
    r.finish();
  }
  index_and_summarize(map);
}

namespace {

constexpr std::size_t kFiguresHeaderBytes = 16;
constexpr std::size_t kFiguresIndexBytes = 12;
constexpr std::size_t kFiguresCellBytes = 8 + 15 * 8;

void write_stats(Writer& w, const Stats& s) {
  for (double v : {s.min, s.p05, s.median, s.p95, s.max}) w.f64(v);
}

Stats read_stats(Reader& r) {
  Stats s;
  for (double* v : {&s.min, &s.p05, &s.median, &s.p95, &s.max}) *v = r.f64();
  return s;
}

}  // namespace

std::string encode_figures(const SafetyMap& map) {
  const std::size_t D = static_cast<std::size_t>(map.num_directions());
  Writer w;
  w.reserve(kFiguresHeaderBytes +
            map.cuboids.size() * (kFiguresIndexBytes + D * kFiguresCellBytes));
  w.tag("SMF1");
  w.u32(static_cast<std::uint32_t>(D));
  w.u64(map.cuboids.size());
  for (const Cuboid& c : map.cuboids) {
    for (int i = 0; i < 3; ++i) w.u32(static_cast<std::uint32_t>(c.index[i]));
  }
  for (const DirectionSummary& s : map.summaries) {
    w.i64(s.count);
    write_stats(w, s.reflected_mass_kg);
    write_stats(w, s.omega_zero_mps);
    write_stats(w, s.omega_free_mps);
  }
  return w.take();
}

void decode_figures(const std::string& bytes, SafetyMap& map) {
  Reader r(bytes, "map figures");
  r.tag("SMF1");
  const std::size_t D = static_cast<std::size_t>(map.num_directions());
  if (r.u32() != D) r.fail("direction count differs from the map's");
  const std::uint64_t count = r.u64();
  // Checked against the bytes before anything is allocated.
  const std::size_t per_cuboid = kFiguresIndexBytes + D * kFiguresCellBytes;
  if (count > (bytes.size() - kFiguresHeaderBytes) / per_cuboid ||
      bytes.size() != kFiguresHeaderBytes + count * per_cuboid) {
    r.fail("size mismatch for " + std::to_string(count) + " cuboids");
  }
  const Vec3 origin = map.params.bounds ? Vec3(map.params.bounds->min()) : Vec3::Zero();
  const double side = map.params.cuboid_side_m;
  map.cuboids.assign(static_cast<std::size_t>(count), {});
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    Cuboid& cuboid = map.cuboids[c];
    for (int i = 0; i < 3; ++i) cuboid.index[i] = static_cast<std::int32_t>(r.u32());
    if (c > 0) {
      const Eigen::Vector3i& before = map.cuboids[c - 1].index;
      if (!std::lexicographical_compare(before.data(), before.data() + 3, cuboid.index.data(),
                                        cuboid.index.data() + 3)) {
        r.fail("cuboid indices out of order");
      }
    }
    // As index_and_summarize sets them, bit for bit.
    const Vec3 low = origin + side * cuboid.index.cast<double>();
    cuboid.bounds = Eigen::AlignedBox3d(low, low + Vec3::Constant(side));
  }
  map.summaries.assign(map.cuboids.size() * D, {});
  for (DirectionSummary& s : map.summaries) {
    s.count = r.i64();
    if (s.count < 1) r.fail("a cuboid without samples");
    s.reflected_mass_kg = read_stats(r);
    s.omega_zero_mps = read_stats(r);
    s.omega_free_mps = read_stats(r);
  }
  r.finish();
}

namespace {

constexpr const char* kFigureNames[] = {"reflected_mass", "omega_zero", "omega_free"};
constexpr const char* kStatisticNames[] = {"min", "p05", "median", "p95", "max"};
constexpr std::size_t kCuboidsHeaderBytes = 16;
constexpr std::size_t kCuboidsEntryBytes = 16;
constexpr std::size_t kValuesHeaderBytes = 12;

Stats& figure_stats(DirectionSummary& s, MapFigure figure) {
  switch (figure) {
    case MapFigure::kReflectedMass:
      return s.reflected_mass_kg;
    case MapFigure::kOmegaZero:
      return s.omega_zero_mps;
    case MapFigure::kOmegaFree:
      break;
  }
  return s.omega_free_mps;
}

double& stats_value(Stats& s, MapStatistic statistic) {
  switch (statistic) {
    case MapStatistic::kMin:
      return s.min;
    case MapStatistic::kP05:
      return s.p05;
    case MapStatistic::kMedian:
      return s.median;
    case MapStatistic::kP95:
      return s.p95;
    case MapStatistic::kMax:
      break;
  }
  return s.max;
}

}  // namespace

std::string figure_column_name(const FigureColumnId& column) {
  return std::string(kFigureNames[static_cast<int>(column.figure)]) + "." +
         kStatisticNames[static_cast<int>(column.statistic)] + "." +
         std::to_string(column.direction);
}

double& figure_value(DirectionSummary& summary, MapFigure figure, MapStatistic statistic) {
  return stats_value(figure_stats(summary, figure), statistic);
}

double figure_value(const DirectionSummary& summary, MapFigure figure, MapStatistic statistic) {
  return figure_value(const_cast<DirectionSummary&>(summary), figure, statistic);
}

std::vector<std::pair<std::string, std::string>> encode_figure_columns(const SafetyMap& map) {
  const std::size_t D = static_cast<std::size_t>(map.num_directions());
  const std::size_t n = map.cuboids.size();
  std::vector<std::pair<std::string, std::string>> columns;
  Writer cuboids;
  cuboids.reserve(kCuboidsHeaderBytes + n * kCuboidsEntryBytes);
  cuboids.tag("SMC1");
  cuboids.u32(static_cast<std::uint32_t>(D));
  cuboids.u64(n);
  for (std::size_t c = 0; c < n; ++c) {
    for (int i = 0; i < 3; ++i) cuboids.u32(static_cast<std::uint32_t>(map.cuboids[c].index[i]));
    cuboids.u32(D > 0 ? static_cast<std::uint32_t>(map.summaries[c * D].count) : 0u);
  }
  columns.emplace_back(std::string(kCuboidsColumn), cuboids.take());
  for (int f = 0; f < 3; ++f) {
    for (int s = 0; s < 5; ++s) {
      for (std::size_t d = 0; d < D; ++d) {
        const FigureColumnId id{static_cast<MapFigure>(f), static_cast<MapStatistic>(s),
                                static_cast<int>(d)};
        Writer w;
        w.reserve(kValuesHeaderBytes + 8 * n);
        w.tag("SMV1");
        w.u64(n);
        for (std::size_t c = 0; c < n; ++c)
          w.f64(figure_value(map.summaries[c * D + d], id.figure, id.statistic));
        columns.emplace_back(figure_column_name(id), w.take());
      }
    }
  }
  return columns;
}

std::vector<std::int64_t> decode_cuboids_column(const std::string& bytes, SafetyMap& map) {
  Reader r(bytes, "map figure column cuboids");
  r.tag("SMC1");
  const std::size_t D = static_cast<std::size_t>(map.num_directions());
  if (r.u32() != D) r.fail("direction count differs from the map's");
  const std::uint64_t count = r.u64();
  // Checked against the bytes before anything is allocated.
  if (count > (bytes.size() - kCuboidsHeaderBytes) / kCuboidsEntryBytes ||
      bytes.size() != kCuboidsHeaderBytes + count * kCuboidsEntryBytes) {
    r.fail("size mismatch for " + std::to_string(count) + " cuboids");
  }
  const Vec3 origin = map.params.bounds ? Vec3(map.params.bounds->min()) : Vec3::Zero();
  const double side = map.params.cuboid_side_m;
  map.cuboids.assign(static_cast<std::size_t>(count), {});
  std::vector<std::int64_t> samples(map.cuboids.size());
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    Cuboid& cuboid = map.cuboids[c];
    for (int i = 0; i < 3; ++i) cuboid.index[i] = static_cast<std::int32_t>(r.u32());
    if (c > 0) {
      const Eigen::Vector3i& before = map.cuboids[c - 1].index;
      if (!std::lexicographical_compare(before.data(), before.data() + 3, cuboid.index.data(),
                                        cuboid.index.data() + 3)) {
        r.fail("cuboid indices out of order");
      }
    }
    // As index_and_summarize sets them, bit for bit.
    const Vec3 low = origin + side * cuboid.index.cast<double>();
    cuboid.bounds = Eigen::AlignedBox3d(low, low + Vec3::Constant(side));
    samples[c] = r.u32();
    if (D > 0 && samples[c] < 1) r.fail("a cuboid without samples");
  }
  r.finish();
  return samples;
}

std::vector<double> decode_figure_column(const std::string& bytes, std::size_t cuboids) {
  Reader r(bytes, "map figure column");
  r.tag("SMV1");
  const std::uint64_t count = r.u64();
  if (count != cuboids || bytes.size() != kValuesHeaderBytes + 8 * count) {
    r.fail("it holds " + std::to_string(count) + " values for " + std::to_string(cuboids) +
           " cuboids");
  }
  std::vector<double> values(cuboids);
  for (double& v : values) v = r.f64();
  r.finish();
  return values;
}

}  // namespace safetymap
