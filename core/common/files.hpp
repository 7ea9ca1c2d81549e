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

// Removes the temp files write_file_atomically(path, ...) of a process that
// died mid-write left beside `path` (".<name>.tmp-<pid>-<tid>"); how many.
// Only for a path no live process of ours is writing.
size_t remove_stale_temp_files(const std::string& path);

// Creates the folder `path` lies in when it is missing (a state directory
// removed while running); false with the reason when that fails. `made`:
// whether it had to be made.
bool ensure_parent_directory(const std::string& path, std::string* error = nullptr, bool* made = nullptr);

}  // namespace segmap
