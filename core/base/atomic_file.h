// Writing files atomically: the content goes to a temporary file beside the target, is flushed to disk,
// then renamed over the target. A crash or a full disk never leaves a partial file under the target name,
// and an existing target stays intact when writing fails.
//
// Thread-safe for distinct targets; blocks on disk I/O.
#pragma once

#include <functional>
#include <string>
#include <string_view>

namespace speechmesh {

// Writes `content` to `path` atomically. Throws speechmesh::Error naming the path on failure.
void WriteFileAtomically(const std::string& path, std::string_view content);

// Calls `write(tmp_path)` to produce the file under a temporary name, then renames it over `path`.
// If `write` throws, the temporary file is removed and the exception propagates.
void ReplaceFileAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

}  // namespace speechmesh
