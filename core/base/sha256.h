// SHA-256 (through OpenSSL's EVP interface), for model checksums and corpus hashes.
#pragma once

#include <string>
#include <string_view>

namespace speechmesh {

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(std::string_view data);
  std::string HexDigest();  // finishes the hash

 private:
  void* ctx_;
};

std::string Sha256Hex(std::string_view data);

}  // namespace speechmesh
