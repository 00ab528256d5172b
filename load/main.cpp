// safetymap-load: load generator for safetymapd (docs/load.md). Exit 0 when every call
// succeeded (or --allow-errors), 1 on failed calls or a setup failure, 2 on a usage error.
#include <malloc.h>

#include <iostream>

#include "load/load_report.hpp"
#include "load/load_runner.hpp"
#include "rpc/grpc_runtime.hpp"

int main(int argc, char** argv) {
  using namespace safetymap;
  rpc::configure_grpc_runtime();
  // glibc gives the top of a thread's heap back to the kernel whenever a free leaves more than
  // the trim threshold there, and gRPC's per-call arenas made that happen on most calls: an
  // madvise, then page faults to get the memory back, a sixth of this process's CPU. Keep up
  // to 64 MiB instead.
  mallopt(M_TRIM_THRESHOLD, 64 << 20);
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--help") {
      std::cout << client::usage("safetymap-load", load::load_flags());
      return 0;
    }
  }
  load::LoadOptions options;
  try {
    options = load::load_options_from(client::Args(load::load_flags(), argc, argv, 1));
  } catch (const std::exception& e) {
    std::cerr << "safetymap-load: " << e.what() << " (see safetymap-load --help)\n";
    return 2;
  }
  try {
    const auto channels =
        load::open_connections(options.server, options.connections, options.deadline_s);
    load::Workloads workloads(options, channels);
    load::LoadRunner runner(options, workloads);
    const load::RunResult result = runner.run(options.progress ? &std::cerr : nullptr);
    std::cout << (options.json ? load::report_json(options, result)
                               : load::report_table(options, result));
    if (result.calls == 0) {
      std::cerr << "safetymap-load: no call was measured\n";
      return 1;
    }
    if (result.errors > 0 && !options.allow_errors) {
      std::cerr << "safetymap-load: " << result.errors << " of " << result.calls << " calls failed";
      if (!result.first_error.empty()) {
        std::cerr << " (first " << result.first_error.begin()->first << ": "
                  << result.first_error.begin()->second << ")";
      }
      std::cerr << "; --allow-errors to exit 0 anyway\n";
      return 1;
    }
  } catch (const std::exception& e) {
    std::cerr << "safetymap-load: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
