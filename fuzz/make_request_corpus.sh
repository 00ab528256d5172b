#!/usr/bin/env bash
# Encodes fuzz/seeds/<selector>-<Message>-<label>.txtpb (protobuf text format) into the binary
# request_fuzzer seeds fuzz/corpus/requests/<selector>-<Message>-<label>: one selector byte, then
# the message. Run after changing a seed or the proto.
set -euo pipefail
cd "$(dirname "$0")/.."
out=fuzz/corpus/requests
mkdir -p "$out"
for seed in fuzz/seeds/*.txtpb; do
  stem=$(basename "$seed" .txtpb)
  selector=${stem%%-*}
  message=${stem#*-}
  message=${message%%-*}
  {
    printf "\\x$(printf %02x "$selector")"
    protoc -I proto --encode="safetymap.v1.$message" proto/safetymap/v1/safetymap.proto <"$seed"
  } >"$out/$stem"
done
echo "make_request_corpus: $(ls fuzz/seeds/*.txtpb | wc -l) seeds in $out"
