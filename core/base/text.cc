#include "core/base/text.h"

#include <cctype>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/base/error.h"

namespace speechmesh {

std::string ReadFileBytes(const std::string& path, const std::string& what) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error(what + " '" + path + "': no such file");
  if (std::filesystem::is_directory(path, ec)) throw Error(what + " '" + path + "': is a directory");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(what + " '" + path + "': cannot be opened");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw Error(what + " '" + path + "': read error");
  return ss.str();
}

std::string NumberKey(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string AsciiLower(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    std::size_t j = i;
    while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

}  // namespace speechmesh
