#pragma once
// SHA-256 (FIPS 180-4) of bytes and files: content hashes for the build cache and the bundle.
#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>

namespace vasculab {

/// Incremental SHA-256. update() any number of times, then hex() once (the hasher is spent).
class Sha256 {
 public:
  Sha256();
  void update(const void* data, size_t size);
  void update(const std::string& bytes) { update(bytes.data(), bytes.size()); }
  /// The 32-byte digest (big-endian words, as FIPS 180-4 prints it); no allocation. The hasher is
  /// spent: call digest() or hex() once.
  std::array<uint8_t, 32> digest();
  /// The digest as 64 lowercase hexadecimal digits.
  std::string hex();

 private:
  void block(const uint8_t* p);
  std::array<uint32_t, 8> h_;
  std::array<uint8_t, 64> buf_{};
  size_t fill_ = 0;
  uint64_t bytes_ = 0;
};

/// SHA-256 of `size` bytes at `data` as 32 bytes, without allocating: for state hashes in
/// real-time loops (e.g. a session journal's periodic state-hash records).
std::array<uint8_t, 32> sha256_digest(const void* data, size_t size);

/// SHA-256 of a string's bytes, 64 lowercase hex digits.
std::string sha256_hex(const std::string& bytes);

/// SHA-256 of a file's content, read in 1 MiB blocks. InputError(path) when it cannot be read.
std::string sha256_file(const std::filesystem::path& path);

}  // namespace vasculab
