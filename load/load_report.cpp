#include "load/load_report.hpp"

#include <vector>

#include "core/common/json.hpp"
#include "core/common/number_text.hpp"

namespace safetymap::load {
namespace {

struct Percentile {
  const char* key;
  double q;
};
constexpr Percentile kPercentiles[] = {{"p50", 0.5}, {"p90", 0.9}, {"p99", 0.99}, {"p999", 0.999}};

double ms(std::uint64_t ns) {
  return 1e-6 * static_cast<double>(ns);
}

std::string mode_text(const LoadOptions& o) {
  if (o.streams()) {
    return std::to_string(o.connections) + " stream" + (o.connections > 1 ? "s" : "") +
           " (one per connection), " +
           (o.rate_hz ? fixed_text(*o.rate_hz, 0) + " messages/s each"
                      : "each message sent when the reply to the one before it has come") +
           (o.whole_arm ? ", the whole arm (every link point)" : "");
  }
  if (o.rate) {
    return "open loop, Poisson arrivals at " + fixed_text(*o.rate, 0) + " calls/s over " +
           std::to_string(o.connections) + " connection" + (o.connections > 1 ? "s" : "");
  }
  return "closed loop, " + std::to_string(o.connections) + " connection" +
         (o.connections > 1 ? "s" : "") + " x " + std::to_string(o.in_flight) + " in flight";
}

std::string workload_text(const LoadOptions& o) {
  std::string out;
  for (const WeightedKind& w : o.mix) {
    out += (out.empty() ? "" : ",") + std::string(kind_name(w.kind));
    if (o.mix.size() > 1) out += "=" + std::to_string(w.weight);
  }
  return out;
}

void latency_json(JsonWriter& json, const LatencyHistogram& h, const char* key = "latency_ms") {
  json.key(key).begin_object();
  for (const Percentile& p : kPercentiles) json.key(p.key).value(ms(h.percentile_ns(p.q)));
  json.key("max").value(ms(h.max_ns()));
  json.key("mean").value(1e-6 * h.mean_ns());
  json.end_object();
}

void status_json(JsonWriter& json, const std::map<std::string, std::uint64_t>& status) {
  json.key("status").begin_object();
  for (const auto& [code, n] : status) json.key(code).value(static_cast<long long>(n));
  json.end_object();
}

double per_s(std::uint64_t calls, double seconds) {
  return seconds > 0 ? static_cast<double>(calls) / seconds : 0.0;
}

}  // namespace

std::string report_json(const LoadOptions& o, const RunResult& r) {
  JsonWriter json;
  json.begin_object();
  json.key("server").value(o.server);
  json.key("workload").value(workload_text(o));
  json.key("mode").value(o.streams() ? "stream" : o.rate ? "open" : "closed");
  json.key("connections").value(o.connections);
  if (o.streams()) {
    json.key("streams").value(o.connections);
    if (o.rate_hz) {
      json.key("rate_hz_per_stream").value(*o.rate_hz);
    } else {
      json.key("rate_hz_per_stream").null();  // saturation
    }
    json.key("whole_arm").value(o.whole_arm);
  } else if (o.rate) {
    json.key("target_rate_per_s").value(*o.rate);
    json.key("max_in_flight").value(o.max_in_flight);
  } else {
    json.key("in_flight_per_connection").value(o.in_flight);
  }
  json.key("batch").value(o.batch);
  json.key("warmup_s").value(o.warmup_s);
  json.key("measured_s").value(r.measured_s);
  json.key("calls").value(static_cast<long long>(r.calls));
  json.key("errors").value(static_cast<long long>(r.errors));
  json.key("calls_per_s").value(per_s(r.calls, r.measured_s));
  latency_json(json, *r.latency);
  json.key("latency_resolution").value(LatencyHistogram::kRelativeResolution);
  if (r.send_delay) latency_json(json, *r.send_delay, "send_delay_ms");
  if (r.round_trip) latency_json(json, *r.round_trip, "round_trip_ms");
  status_json(json, r.status);
  json.key("first_error").begin_object();
  for (const auto& [code, message] : r.first_error) json.key(code).value(message);
  json.end_object();
  json.key("client_cpu_s").value(r.client_cpu_s);
  json.key("client_cpu_s_per_call")
      .value(r.calls ? r.client_cpu_s / static_cast<double>(r.calls) : 0.0);
  if (r.server_cpu_s) {
    json.key("server_cpu_s").value(*r.server_cpu_s);
    json.key("server_cpu_s_per_call")
        .value(r.calls ? *r.server_cpu_s / static_cast<double>(r.calls) : 0.0);
  } else {
    json.key("server_cpu_s").null();
    json.key("server_cpu_s_per_call").null();
  }
  json.key("kinds").begin_array();
  for (const KindResult& k : r.kinds) {
    json.begin_object();
    json.key("kind").value(kind_name(k.kind));
    json.key("calls").value(static_cast<long long>(k.calls));
    json.key("calls_per_s").value(per_s(k.calls, r.measured_s));
    latency_json(json, *k.latency);
    status_json(json, k.status);
    json.end_object();
  }
  json.end_array();
  json.end_object();
  return json.str() + "\n";
}

std::string report_table(const LoadOptions& o, const RunResult& r) {
  std::string out =
      "safetymap-load " + o.server + ": " + workload_text(o) +
      (o.uses(Kind::kQuery) && o.batch > 1 ? " (batch " + std::to_string(o.batch) + ")" : "") +
      ", " + mode_text(o) + "; " + fixed_text(r.measured_s, 2) + " s measured after " +
      fixed_text(o.warmup_s, 1) + " s warm-up\n";
  std::vector<std::vector<std::string>> rows = {
      {"kind", "calls", "calls/s", "p50_ms", "p90_ms", "p99_ms", "p99.9_ms", "max_ms", "errors"}};
  auto row = [&](const std::string& name, std::uint64_t calls, const LatencyHistogram& h,
                 const std::map<std::string, std::uint64_t>& status) {
    std::uint64_t errors = calls;
    if (const auto ok = status.find("OK"); ok != status.end()) errors -= ok->second;
    std::vector<std::string> cells = {name, std::to_string(calls),
                                      fixed_text(per_s(calls, r.measured_s), 0)};
    for (const Percentile& p : kPercentiles)
      cells.push_back(fixed_text(ms(h.percentile_ns(p.q)), 3));
    cells.push_back(fixed_text(ms(h.max_ns()), 3));
    cells.push_back(std::to_string(errors));
    rows.push_back(std::move(cells));
  };
  for (const KindResult& k : r.kinds) row(kind_name(k.kind), k.calls, *k.latency, k.status);
  if (r.kinds.size() > 1) row("all", r.calls, *r.latency, r.status);
  std::vector<std::size_t> width(rows.front().size(), 0);
  for (const auto& cells : rows) {
    for (std::size_t i = 0; i < cells.size(); ++i) width[i] = std::max(width[i], cells[i].size());
  }
  for (const auto& cells : rows) {
    std::string line;
    for (std::size_t i = 0; i < cells.size(); ++i) {
      const std::string pad(width[i] - cells[i].size(), ' ');
      line += i == 0 ? cells[i] + pad : "  " + pad + cells[i];
    }
    out += line + "\n";
  }
  if (r.send_delay && r.round_trip) {
    auto line = [](const std::string& what, const LatencyHistogram& h) {
      return what + ": p50 " + fixed_text(ms(h.percentile_ns(0.5)), 3) + " ms, p99 " +
             fixed_text(ms(h.percentile_ns(0.99)), 3) + " ms, p99.9 " +
             fixed_text(ms(h.percentile_ns(0.999)), 3) + " ms, max " +
             fixed_text(ms(h.max_ns()), 3) + " ms\n";
    };
    out += line("of which sent after the scheduled time", *r.send_delay);
    out += line("round trip from the send to the reply", *r.round_trip);
  }
  out += "status:";
  for (const auto& [code, n] : r.status) out += " " + code + "=" + std::to_string(n);
  out += "\n";
  for (const auto& [code, message] : r.first_error) out += "first " + code + ": " + message + "\n";
  const double calls = static_cast<double>(std::max<std::uint64_t>(1, r.calls));
  out += std::string(o.streams() ? "cpu per message" : "cpu per call") + ": client " +
         fixed_text(1e6 * r.client_cpu_s / calls, 1) + " us";
  if (r.server_cpu_s) {
    out += ", server " + fixed_text(1e6 * *r.server_cpu_s / calls, 1) + " us";
  } else if (!r.server_cpu_error.empty()) {
    out += ", server unknown (" + r.server_cpu_error + ")";
  } else {
    out += " (server: give --metrics HOST:PORT or --server-pid PID)";
  }
  out += "\nlatency percentiles are within " +
         fixed_text(100 * LatencyHistogram::kRelativeResolution, 1) + " % above the true value" +
         (o.rate ? ", counted from each call's scheduled time" : "") +
         (o.streams() ? "; a call is one message and its reply" +
                            std::string(o.rate_hz ? ", timed from its scheduled send time" : "")
                      : "") +
         "\n";
  return out;
}

}  // namespace safetymap::load
