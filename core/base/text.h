// Small text and file helpers shared by the readers (labels, meshes, inventories, configuration).
// Pure functions; ReadFileBytes blocks on file I/O.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace speechmesh {

// Reads a whole file; throws speechmesh::Error "what 'path': no such file | is a directory | ...".
std::string ReadFileBytes(const std::string& path, const std::string& what);

// Lower-cases ASCII letters.
std::string AsciiLower(std::string_view s);

// A number as a short text, as an ostream writes it by default ("0.5", "160", "1e-05"): a table's key.
std::string NumberKey(double v);

// The whitespace-separated fields of one line.
std::vector<std::string_view> SplitFields(std::string_view line);

// Calls f(line, line_number) for every line (1-based), without the '\n' and a trailing '\r'.
template <typename F>
void ForEachLine(std::string_view text, F&& f) {
  int line_no = 0;
  std::size_t at = 0;
  while (at < text.size()) {
    std::size_t nl = text.find('\n', at);
    if (nl == std::string_view::npos) nl = text.size();
    std::string_view line = text.substr(at, nl - at);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    f(line, ++line_no);
    at = nl + 1;
  }
}

}  // namespace speechmesh
