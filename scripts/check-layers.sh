#!/usr/bin/env bash
# The layering rules of docs/architecture.md (section 2), checked on a source tree:
#   - every #include in a layer folder names a folder that the layer may use (a layer may be a
#     subfolder of another, as cli/flags/ of cli/: its files are judged as its own);
#   - every project target a layer's CMakeLists.txt links is defined in such a folder;
#   - inside server/, neither transport includes the other, and the transport-neutral files
#     include neither; neither transport's library links the other, and the neutral and
#     operations libraries link neither (section 2, "Inside server/");
#   - inside storage/, neither backend (sqlite/, postgres/) includes or links the other, and the
#     neutral files include neither, nor SQLite's or libpq's headers (section 2, "Inside storage/").
# Generated proto headers ("safetymap/v1/...", "grpc/health/v1/...") count as the layer proto.
# tests/, bench/ and fuzz/ may use every layer and are not checked.
# Usage: scripts/check-layers.sh [SOURCE_DIR]   (default: the tree this script is in)
# Prints one line per broken rule (file:line: what is wrong) and exits 1; exits 0 when clean.
set -euo pipefail
ROOT=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}
[[ -d $ROOT/core && -d $ROOT/server ]] || {
  echo "check-layers: '$ROOT' is not the Safety Map source tree (no core/ or server/)" >&2
  exit 2
}

# What each layer may include or link, itself included (docs/architecture.md, section 2).
declare -A MAY_USE=(
  [util]="util"
  [core]="core"
  [storage]="util storage"
  [engine]="util core storage engine"
  [export]="core export"
  [rpc]="core engine proto rpc"
  [server]="util core storage engine export proto rpc server"
  [client]="proto rpc client"
  [cli]="util core storage engine export proto rpc client cli cli/flags"
  [cli/flags]="core engine cli/flags"
  [load]="core engine proto rpc cli/flags load"
)
LAYERS=(util core storage engine export rpc server client cli cli/flags load)
RULES="docs/architecture.md, section 2"

allowed() {  # allowed LAYER USED
  local word
  for word in ${MAY_USE[$1]}; do [[ $word == "$2" ]] && return 0; done
  return 1
}

allowed_list() {  # the layer's allowed folders, for messages: "core/, storage/ and engine/"
  local out="" word
  for word in ${MAY_USE[$1]}; do
    [[ $word == proto ]] && word="proto (generated headers)" || word="$word/"
    out+="${out:+, }$word"
  done
  echo "$out"
}

# The layer an include path belongs to, or nothing for a path outside the layers.
layer_of_include() {
  local path=$1
  case $path in
    safetymap/* | grpc/health/*) echo proto ;;
    */*)
      local top=${path%%/*}
      [[ -n ${MAY_USE[$top]+set} ]] && echo "$top"
      ;;
  esac
  return 0
}

# The layers inside LAYER's folder (cli/flags inside cli), whose files are judged as their own.
nested_layers() {  # nested_layers LAYER
  local other
  for other in "${LAYERS[@]}"; do [[ $other == "$1"/* ]] && echo "$other"; done
  return 0
}

# The CMakeLists.txt files of LAYER's folder, but for those of its nested layers.
layer_cmake_files() {  # layer_cmake_files LAYER
  local prune=() nested
  while IFS= read -r nested; do
    [[ -n $nested ]] && prune+=(-path "$ROOT/$nested" -prune -o)
  done < <(nested_layers "$1")
  find "$ROOT/$1" "${prune[@]}" -name CMakeLists.txt -print
}

failures=0
report() {
  echo "$1"
  failures=$((failures + 1))
}

# 1. Includes: one grep per layer, its hits judged by awk.
for layer in "${LAYERS[@]}"; do
  [[ -d $ROOT/$layer ]] || continue
  while IFS= read -r problem; do
    report "$problem"
  done < <(grep -rnE --include='*.cpp' --include='*.hpp' --include='*.h' --include='*.cc' \
             '^[[:space:]]*#[[:space:]]*include[[:space:]]*["<]' "$ROOT/$layer" |
           awk -v root="$ROOT/" -v layer="$layer" -v may="${MAY_USE[$layer]}" \
               -v layers="${LAYERS[*]}" -v listed="$(allowed_list "$layer")" -v rules="$RULES" \
               -v nested="$(nested_layers "$layer" | tr '\n' ' ')" '
             BEGIN {
               n = split(may, m, " "); for (i = 1; i <= n; ++i) ok[m[i]] = 1
               n = split(layers, l, " "); for (i = 1; i <= n; ++i) known[l[i]] = 1
               inner = split(nested, inside, " ")
             }
             {
               file = $0; sub(/:.*/, "", file)
               for (i = 1; i <= inner; ++i) if (index(file, root inside[i] "/") == 1) next
               rest = substr($0, length(file) + 2)
               line = rest; sub(/:.*/, "", line)
               path = rest
               sub(/^[^#]*#[[:space:]]*include[[:space:]]*["<]/, "", path)
               sub(/[">].*/, "", path)
               used = ""
               if (path ~ /^safetymap\// || path ~ /^grpc\/health\//) used = "proto"
               else if (index(path, "/")) {
                 top = path; sub(/\/.*/, "", top); if (top in known) used = top
                 if (match(path, /^[^\/]+\/[^\/]+\//) && substr(path, 1, RLENGTH - 1) in known)
                   used = substr(path, 1, RLENGTH - 1)
               }
               if (used == "" || used in ok) next
               shown = used == "proto" ? "proto" : used "/"
               if (index(file, root) == 1) file = substr(file, length(root) + 1)
               printf "%s:%s: %s/ includes %s (\"%s\"); %s/ may include only %s (%s)\n",
                      file, line, layer, shown, path, layer, listed, rules
             }')
done

# 2. Links: which layer defines each project target, then what each layer's CMake links.
declare -A TARGET_LAYER=()
for layer in "${LAYERS[@]}" proto; do
  [[ -d $ROOT/$layer ]] || continue
  while IFS= read -r target; do
    TARGET_LAYER[$target]=$layer
  done < <(layer_cmake_files "$layer" | xargs -r cat 2>/dev/null |
             sed -E 's/#.*//' |
             grep -oE 'add_(library|executable|custom_target)\([[:space:]]*[A-Za-z0-9_.+-]+' |
             sed -E 's/.*\([[:space:]]*//' || true)
done

# Each target_link_libraries(...) call of a CMake file on one line: "LINE<TAB>ARGUMENTS".
link_calls() {
  awk '
    { sub(/#.*/, "") }
    !open && /target_link_libraries[[:space:]]*\(/ { open = 1; start = NR; call = "" }
    open {
      call = call " " $0
      if (index($0, ")")) {
        sub(/.*target_link_libraries[[:space:]]*\(/, "", call)
        sub(/\).*/, "", call)
        gsub(/[()]/, " ", call)
        print start "\t" call
        open = 0
      }
    }' "$1"
}

for layer in "${LAYERS[@]}"; do
  [[ -d $ROOT/$layer ]] || continue
  while IFS= read -r cmake; do
    while IFS=$'\t' read -r line call; do
      for word in $call; do
        used=${TARGET_LAYER[$word]:-}
        [[ -z $used ]] && continue
        if ! allowed "$layer" "$used"; then
          report "${cmake#"$ROOT"/}:$line: $layer/ links $word, a target of $used/; $layer/ may link only targets of $(allowed_list "$layer") ($RULES)"
        fi
      done
    done < <(link_calls "$cmake")
  done < <(layer_cmake_files "$layer")
done

# 3. Inside server/: files by group (docs/architecture.md, section 2, "Inside server/").
#   grpc        grpc_service.*                     the gRPC reactors
#   http        http_*                             the HTTP endpoint and the JSON API
#   operations  config.* logging.* metrics.* metrics_http.* daemon.* main.cpp testing_main.cpp
#               (start, flags, logs, metrics: may use both transports)
#   neutral     every other file                   handlers, admission, call gate, state, registry
# The gRPC transport is grpcpp/ (but for its status and metadata value types,
# grpcpp/support/status.h and grpcpp/support/string_ref.h), the generated *.grpc.pb.h and
# server/grpc_service.hpp; the HTTP transport is httplib.h and server/http_*.hpp. Neutral files
# include neither, and each transport does not include the other.
# One grep and one awk: the group of each file and the transport of each include it names.
if [[ -d $ROOT/server ]]; then
  while IFS= read -r problem; do
    report "$problem"
  done < <(grep -rnE --include='*.cpp' --include='*.hpp' --include='*.h' \
             '^[[:space:]]*#[[:space:]]*include[[:space:]]*["<]' "$ROOT/server" |
           awk -v root="$ROOT/" -v rules="$RULES" '
             function group_of(name) {
               sub(/.*\//, "", name)
               if (name ~ /^grpc_service\./) return "grpc"
               if (name ~ /^http_/) return "http"
               if (name ~ /^(config|logging|metrics|metrics_http|daemon)\./ ||
                   name == "main.cpp" || name == "testing_main.cpp") return "operations"
               return "neutral"
             }
             function transport_of(path) {
               if (path == "grpcpp/support/status.h" || path == "grpcpp/support/string_ref.h") return ""
               if (path ~ /^grpcpp\// || path ~ /\.grpc\.pb\.h$/ || path == "server/grpc_service.hpp") return "grpc"
               if (path == "httplib.h" || path ~ /^server\/http_.*\.hpp$/) return "http"
               return ""
             }
             {
               file = $0; sub(/:.*/, "", file)
               rest = substr($0, length(file) + 2)
               line = rest; sub(/:.*/, "", line)
               path = substr(rest, length(line) + 2)
               sub(/^[^#]*#[[:space:]]*include[[:space:]]*["<]/, "", path)
               sub(/[">].*/, "", path)
               group = group_of(file)
               used = transport_of(path)
               if (used == "" || group == "operations" || group == used) next
               shown = file
               if (index(shown, root) == 1) shown = substr(shown, length(root) + 1)
               if (group == "neutral")
                 printf "%s:%s: %s is transport-neutral and includes the %s transport (\"%s\"); neutral server files include neither transport (%s, Inside server/)\n", shown, line, shown, used, path, rules
               else
                 printf "%s:%s: %s is of the %s transport and includes the %s transport (\"%s\"); a transport includes only itself, neutral files and operations (%s, Inside server/)\n", shown, line, shown, group, used, path, rules
             }')
fi

# 4. Inside server/: the groups' libraries (docs/architecture.md, section 2, "Inside server/").
# Neither transport's library links the other transport; the neutral and operations libraries
# below them link neither; none links the daemon's library, which starts both.
server_library_group() {
  case $1 in
    safetymap_server_ops) echo operations ;;
    safetymap_server_neutral) echo neutral ;;
    safetymap_server_grpc) echo grpc ;;
    safetymap_server_http) echo http ;;
  esac
  return 0
}
transport_of_target() {
  case $1 in
    safetymap_server_grpc | gRPC::*) echo grpc ;;
    safetymap_server_http | PkgConfig::HTTPLIB) echo http ;;
    safetymap_server) echo daemon ;;
  esac
  return 0
}
if [[ -f $ROOT/server/CMakeLists.txt ]]; then
  while IFS=$'\t' read -r line call; do
    read -r target words <<<"$call"
    group=$(server_library_group "$target")
    [[ -z $group ]] && continue
    for word in $words; do
      used=$(transport_of_target "$word")
      [[ -z $used || $used == "$group" ]] && continue
      report "server/CMakeLists.txt:$line: $target ($group) links $word ($used); a transport's library links only itself, the neutral and the operations libraries, which link neither transport nor the daemon's ($RULES, Inside server/)"
    done
  done < <(link_calls "$ROOT/server/CMakeLists.txt")
fi

# 5. Inside storage/: files by group (docs/architecture.md, section 2, "Inside storage/").
#   sqlite    storage/sqlite/      the SQLite backend: connection, statements, store, migrations
#   postgres  storage/postgres/    the PostgreSQL backend: connection, store, migrations
#   opener    storage/store_url.*  the --db parser, which opens either backend
#   neutral   every other file     Store, rules, errors, deadlines, schema versions, the copy
# A backend is its folder and its C library's header (sqlite3.h, libpq-fe.h). Neutral files
# include neither backend; each backend does not include the other.
if [[ -d $ROOT/storage ]]; then
  while IFS= read -r problem; do
    report "$problem"
  done < <(grep -rnE --include='*.cpp' --include='*.hpp' --include='*.h' \
             '^[[:space:]]*#[[:space:]]*include[[:space:]]*["<]' "$ROOT/storage" |
           awk -v root="$ROOT/storage/" -v rules="$RULES" '
             function backend_of(path) {
               if (path ~ /^storage\/sqlite\// || path == "sqlite3.h") return "sqlite"
               if (path ~ /^storage\/postgres\// || path == "libpq-fe.h") return "postgres"
               return ""
             }
             {
               file = $0; sub(/:.*/, "", file)
               rest = substr($0, length(file) + 2)
               line = rest; sub(/:.*/, "", line)
               path = substr(rest, length(line) + 2)
               sub(/^[^#]*#[[:space:]]*include[[:space:]]*["<]/, "", path)
               sub(/[">].*/, "", path)
               relative = index(file, root) == 1 ? substr(file, length(root) + 1) : file
               group = "neutral"
               if (relative ~ /^sqlite\//) group = "sqlite"
               else if (relative ~ /^postgres\//) group = "postgres"
               else if (relative ~ /^store_url\./) group = "opener"
               used = backend_of(path)
               if (used == "" || group == "opener" || group == used) next
               shown = "storage/" relative
               if (group == "neutral")
                 printf "%s:%s: %s is backend-neutral and includes the %s backend (\"%s\"); neutral storage files include neither backend (%s, Inside storage/)\n", shown, line, shown, used, path, rules
               else
                 printf "%s:%s: %s is of the %s backend and includes the %s backend (\"%s\"); a backend includes only itself and the neutral files (%s, Inside storage/)\n", shown, line, shown, group, used, path, rules
             }')
fi

# 6. Inside storage/: the backends' libraries (docs/architecture.md, section 2, "Inside storage/").
# Neither backend's library links the other backend or the opener; the neutral library links
# neither backend.
storage_library_group() {
  case $1 in
    safetymap_storage_neutral) echo neutral ;;
    safetymap_storage_sqlite) echo sqlite ;;
    safetymap_storage_postgres) echo postgres ;;
  esac
  return 0
}
backend_of_target() {
  case $1 in
    safetymap_storage_sqlite | SQLite::SQLite3) echo sqlite ;;
    safetymap_storage_postgres | PkgConfig::LIBPQ) echo postgres ;;
    safetymap_storage) echo opener ;;
  esac
  return 0
}
if [[ -d $ROOT/storage ]]; then
  while IFS= read -r cmake; do
    while IFS=$'\t' read -r line call; do
      read -r target words <<<"$call"
      group=$(storage_library_group "$target")
      [[ -z $group ]] && continue
      for word in $words; do
        used=$(backend_of_target "$word")
        [[ -z $used || $used == "$group" ]] && continue
        report "${cmake#"$ROOT"/}:$line: $target ($group) links $word ($used); a backend's library links only itself and the neutral library, which links neither backend nor the opener ($RULES, Inside storage/)"
      done
    done < <(link_calls "$cmake")
  done < <(find "$ROOT/storage" -name CMakeLists.txt)
fi

if ((failures > 0)); then
  echo "check-layers: $failures layering rule(s) broken (see $RULES)" >&2
  exit 1
fi
echo "check-layers: every include and link follows $RULES"
