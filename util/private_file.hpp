#pragma once
// Reading a file that holds secrets (the database password, the bearer tokens).
#include <string>

namespace safetymap {

/// Reads a file that holds a secret (a password, tokens) through one descriptor, refusing one
/// that group or others may access. Errors (std::runtime_error) start with `what`, e.g.
/// "--db-password-file 'F'", and never show the content.
std::string read_private_file(const std::string& path, const std::string& what);

}  // namespace safetymap
