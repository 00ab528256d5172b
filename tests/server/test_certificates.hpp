#pragma once
// Certificates made at test time with openssl in a test directory: ca.pem/ca.key, a server
// certificate for 127.0.0.1 and localhost (server.pem/server.key) and a client certificate
// (client.pem/client.key), all signed by the CA.
#include <cstdlib>
#include <string>

#include "server_harness.hpp"

namespace safetymap::testing {

/// False when openssl is missing or fails.
inline bool make_certificates(const TempDir& dir) {
  const std::string d = dir.path();
  const std::string ec = " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes ";
  const std::string script =
      "cd " + d + " && openssl req -x509" + ec +
      "-keyout ca.key -out ca.pem -days 1 -subj /CN=test-ca &&"
      " openssl req" +
      ec +
      "-keyout server.key -out server.csr -subj /CN=localhost &&"
      " printf 'subjectAltName=IP:127.0.0.1,DNS:localhost' > san.ext &&"
      " openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem"
      " -days 1 -extfile san.ext &&"
      " openssl req" +
      ec +
      "-keyout client.key -out client.csr -subj /CN=test-client &&"
      " openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out client.pem "
      "-days 1";
  return std::system(("(" + script + ") >/dev/null 2>&1").c_str()) == 0;
}

}  // namespace safetymap::testing
