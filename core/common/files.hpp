#pragma once
// Whole-file reads and atomic writes (temp file, fsync, rename, fsync of the
// directory), so that a crash never leaves a half-written output behind.
#include <string>
#include <string_view>

#include "core/common/result.hpp"

namespace segmap {

Result<std::string> read_file(const std::string& path);
// `durable` also fsyncs the file and its directory; outputs that can be
// regenerated (rendered scans) skip it and keep only the atomic rename.
Status write_file_atomically(const std::string& path, std::string_view bytes, bool durable = true);

// Creates the folder `path` lies in when it is missing (a state directory
// removed while running); false with the reason when that fails.
bool ensure_parent_directory(const std::string& path, std::string* error = nullptr);

}  // namespace segmap
