#!/usr/bin/env bash
# scripts/check-layers.sh on a copy of the source tree: the copy as it is passes; with an
# upward include injected into each of several layers, a CLI target linking a server target,
# the load generator including and linking the CLI's private parts (it may use only cli/flags/),
# the client library including the CLI, includes between server/'s transports and from its
# neutral files into them, links between its transports' libraries and from its neutral library
# into one, and the same between storage/'s backends and from its neutral files and library into
# one, it fails and
# names every file:line and the rule broken.
# Usage: tests/layers/check_layers_test.sh SOURCE_DIR
set -euo pipefail
SOURCE=${1:?usage: check_layers_test.sh SOURCE_DIR}
CHECK=$SOURCE/scripts/check-layers.sh
COPY=$(mktemp -d)
trap 'rm -rf "$COPY"' EXIT
for folder in util core storage engine export rpc server client cli load proto; do
  cp -r "$SOURCE/$folder" "$COPY/"
done

fail() {
  echo "FAIL: $1" >&2
  exit 1
}

bash "$CHECK" "$COPY" >"$COPY/clean.out" 2>&1 || { cat "$COPY/clean.out"; fail "the unchanged copy does not pass"; }

# insert FILE LINE TEXT: TEXT becomes line LINE of FILE.
insert() { sed -i "$2i $3" "$COPY/$1"; }
insert cli/remote_commands.cpp 2 '#include "server/handlers.hpp"'
insert load/workloads.cpp 2 '#include "cli/text_table.hpp"'
insert client/library/client.cpp 2 '#include "cli/flags/cli_args.hpp"'
insert core/common/error.hpp 2 '#include "engine/service.hpp"'
insert storage/store.hpp 2 '#include <core/model/model.hpp>'
insert util/sha256.hpp 2 '#include "storage/error.hpp"'
insert rpc/convert.cpp 2 '  #  include "server/status.hpp"'
insert server/handlers.cpp 2 '#include "cli/text_table.hpp"'
insert export/csv_json.cpp 2 '#include "safetymap/v1/safetymap.pb.h"'
insert server/call_gate.hpp 2 '#include <grpcpp/server_context.h>'
insert server/handlers.hpp 2 '#include "server/http_api.hpp"'
insert server/http_api.cpp 2 '#include "server/grpc_service.hpp"'
insert server/grpc_service.cpp 2 '#include <httplib.h>'
insert storage/schema_versions.hpp 2 '#include <sqlite3.h>'
insert storage/sqlite/database.cpp 2 '#include "storage/postgres/connection.hpp"'
insert storage/postgres/postgres_store.cpp 2 '#include "storage/sqlite/database.hpp"'
echo 'target_link_libraries(safetymap_cli PUBLIC safetymap_server)' >>"$COPY/cli/CMakeLists.txt"
link_line=$(wc -l <"$COPY/cli/CMakeLists.txt")
echo 'target_link_libraries(safetymap_load PUBLIC safetymap_cli)' >>"$COPY/load/CMakeLists.txt"
load_link_line=$(wc -l <"$COPY/load/CMakeLists.txt")
echo 'target_link_libraries(safetymap_server_grpc PRIVATE safetymap_server_http)' >>"$COPY/server/CMakeLists.txt"
grpc_link_line=$(wc -l <"$COPY/server/CMakeLists.txt")
printf 'target_link_libraries(safetymap_server_neutral\n  PRIVATE PkgConfig::HTTPLIB)\n' >>"$COPY/server/CMakeLists.txt"
neutral_link_line=$(($(wc -l <"$COPY/server/CMakeLists.txt") - 1))
echo 'target_link_libraries(safetymap_storage_sqlite PRIVATE safetymap_storage_postgres)' >>"$COPY/storage/sqlite/CMakeLists.txt"
sqlite_link_line=$(wc -l <"$COPY/storage/sqlite/CMakeLists.txt")
echo 'target_link_libraries(safetymap_storage_neutral PRIVATE SQLite::SQLite3)' >>"$COPY/storage/CMakeLists.txt"
storage_neutral_link_line=$(wc -l <"$COPY/storage/CMakeLists.txt")

status=0
bash "$CHECK" "$COPY" >"$COPY/bad.out" 2>&1 || status=$?
cat "$COPY/bad.out"
[[ $status == 1 ]] || fail "exit status $status, expected 1"

expect() {
  grep -qF -- "$1" "$COPY/bad.out" || fail "no line: $1"
}
expect 'cli/remote_commands.cpp:2: cli/ includes server/ ("server/handlers.hpp"); cli/ may include only util/, core/, storage/, engine/, export/, proto (generated headers), rpc/, client/, cli/, cli/flags/ (docs/architecture.md, section 2)'
expect 'load/workloads.cpp:2: load/ includes cli/ ("cli/text_table.hpp"); load/ may include only core/, engine/, proto (generated headers), rpc/, cli/flags/, load/'
expect 'client/library/client.cpp:2: client/ includes cli/flags/ ("cli/flags/cli_args.hpp"); client/ may include only proto (generated headers), rpc/, client/'
expect 'core/common/error.hpp:2: core/ includes engine/ ("engine/service.hpp"); core/ may include only core/ (docs/architecture.md, section 2)'
expect 'storage/store.hpp:2: storage/ includes core/ ("core/model/model.hpp"); storage/ may include only util/, storage/'
expect 'util/sha256.hpp:2: util/ includes storage/ ("storage/error.hpp"); util/ may include only util/'
expect 'rpc/convert.cpp:2: rpc/ includes server/ ("server/status.hpp"); rpc/ may include only core/, engine/, proto (generated headers), rpc/'
expect 'server/handlers.cpp:2: server/ includes cli/ ("cli/text_table.hpp")'
expect 'export/csv_json.cpp:2: export/ includes proto ("safetymap/v1/safetymap.pb.h"); export/ may include only core/, export/'
expect "cli/CMakeLists.txt:$link_line: cli/ links safetymap_server, a target of server/"
expect "load/CMakeLists.txt:$load_link_line: load/ links safetymap_cli, a target of cli/; load/ may link only targets of core/, engine/, proto (generated headers), rpc/, cli/flags/, load/"
expect 'server/call_gate.hpp:2: server/call_gate.hpp is transport-neutral and includes the grpc transport ("grpcpp/server_context.h"); neutral server files include neither transport'
expect 'server/handlers.hpp:2: server/handlers.hpp is transport-neutral and includes the http transport ("server/http_api.hpp")'
expect 'server/http_api.cpp:2: server/http_api.cpp is of the http transport and includes the grpc transport ("server/grpc_service.hpp"); a transport includes only itself'
expect 'server/grpc_service.cpp:2: server/grpc_service.cpp is of the grpc transport and includes the http transport ("httplib.h")'
expect "server/CMakeLists.txt:$grpc_link_line: safetymap_server_grpc (grpc) links safetymap_server_http (http); a transport's library links only itself"
expect "server/CMakeLists.txt:$neutral_link_line: safetymap_server_neutral (neutral) links PkgConfig::HTTPLIB (http)"
expect 'storage/schema_versions.hpp:2: storage/schema_versions.hpp is backend-neutral and includes the sqlite backend ("sqlite3.h"); neutral storage files include neither backend'
expect 'storage/sqlite/database.cpp:2: storage/sqlite/database.cpp is of the sqlite backend and includes the postgres backend ("storage/postgres/connection.hpp"); a backend includes only itself'
expect 'storage/postgres/postgres_store.cpp:2: storage/postgres/postgres_store.cpp is of the postgres backend and includes the sqlite backend ("storage/sqlite/database.hpp")'
expect "storage/sqlite/CMakeLists.txt:$sqlite_link_line: safetymap_storage_sqlite (sqlite) links safetymap_storage_postgres (postgres); a backend's library links only itself"
expect "storage/CMakeLists.txt:$storage_neutral_link_line: safetymap_storage_neutral (neutral) links SQLite::SQLite3 (sqlite)"
expect 'check-layers: 22 layering rule(s) broken'
echo "PASS: the clean copy passes; 22 injected violations are each reported"
