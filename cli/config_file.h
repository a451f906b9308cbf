// cli/config_file.h — `hetnet train --config FILE`: options from a file.
//
// The file holds one option a line as `name = value` (the long option names
// without "--"; `#` starts a comment; a `[train]` section header is allowed;
// values may be quoted; flags take true/false; a UTF-8 byte-order mark is skipped). Options given on the command
// line win over the file's. The file's options are spliced into the argument
// list before parsing, so they go through exactly the same checks.
#pragma once

#include <string>
#include <vector>

namespace hn::cli {

// Returns argv with every "--config FILE" (or --config=FILE) of the subcommand
// `sub` replaced by the file's options. Throws std::runtime_error naming the
// file and line when the file cannot be read or a line is malformed.
std::vector<std::string> expand_config(int argc, char** argv, const std::string& sub);

}  // namespace hn::cli
