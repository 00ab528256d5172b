#pragma once
// Robot names and the text of messages: the robot name grammar (docs/security.md), the escaping
// of names and values echoed in messages, and the suggestions of a NOT_FOUND. The server's
// handlers and the CLI's local commands both reach the grammar through Service::register_robot.
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace safetymap::engine {

/// `text` in single quotes for a message: printable UTF-8 as is; backslash and quote as \\ and
/// \'; control characters as \n, \t, \r or \u{XXXX}; invisible format and bidirectional
/// characters as \u{XXXX}; bytes that are not UTF-8 as \xHH. The result never contains a control
/// character, so an echoed value cannot cut a message short or forge a line.
std::string quoted_text(std::string_view text);

/// A whole message made safe to send: control, format and bidirectional characters and invalid
/// bytes escaped as quoted_text() does, backslashes left as they are (values quoted_text() already
/// escaped stay readable), and cut at a UTF-8 boundary so that it holds at most `max_bytes` bytes
/// (>= 64), ending in "... (N bytes cut)" when cut.
std::string bounded_message(std::string_view text, std::size_t max_bytes);

/// Why `name` breaks the robot name grammar, as "name 'x': <reason>"; empty when it does not.
/// A name is 1 to max_bytes bytes of valid UTF-8, without control, format or bidirectional
/// characters, without leading or trailing whitespace, and not all digits (ids are digits).
std::string robot_name_problem(std::string_view name, std::size_t max_bytes);

/// Throws InvalidInput with robot_name_problem() when there is one.
void check_robot_name(std::string_view name, std::size_t max_bytes);

/// `text` with ASCII letters in lower case: robot names are unique under this key (the store
/// compares them with SQLite's NOCASE, which folds the same letters).
std::string case_folded(std::string_view text);

/// Up to `count` of `known` close to the name `wanted`, closest first: the same but for letter
/// case, names starting with it (letter case ignored), and names a few edits away.
std::vector<std::string> close_names(std::string_view wanted, const std::vector<std::string>& known,
                                     std::size_t count);

}  // namespace safetymap::engine
