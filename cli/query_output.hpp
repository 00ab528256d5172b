#pragma once
// The one output of `query` and `local query`: --json, one JSON line per configuration;
// --csv, one record per configuration and point; otherwise for people, a sentence for one
// configuration and, for a batch, a table with each configuration's index.
#include <iosfwd>
#include <optional>

#include "cli/flags/shared_flags.hpp"
#include "cli/text_table.hpp"
#include "engine/query.hpp"

namespace safetymap::client {

class QueryOutput {
 public:
  /// `configurations`: how many will be added (one: the sentence; more: the table).
  QueryOutput(std::ostream& out, OutputFormat format, const engine::QueryRequest& request,
              std::size_t configurations);

  /// The result at the configuration of index `index` (0-based, in the order given).
  void add(std::size_t index, const Eigen::Ref<const VecX>& q, const engine::QueryResult& result);
  /// Prints the table, if there is one.
  void finish();

 private:
  std::ostream& out_;
  OutputFormat format_;
  const engine::QueryRequest& request_;
  std::vector<std::string> regions_;  // the table's region columns
  std::optional<TextTable> table_;
};

}  // namespace safetymap::client
