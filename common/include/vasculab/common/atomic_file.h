#pragma once
// Outputs are written to a temporary file beside the target and renamed over it on commit, so a
// failed or interrupted run never leaves a half-written file behind.
#include <filesystem>
#include <string>

namespace vasculab {

class AtomicOutput {
 public:
  /// Prepares to write `target`. The temporary path keeps the target's extension (".nii.gz"
  /// included) so that writers choosing a format by extension still work. Throws InputError when
  /// the target's folder does not exist.
  explicit AtomicOutput(std::filesystem::path target);
  ~AtomicOutput();  // removes the temporary file unless committed
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::filesystem::path& temp_path() const { return temp_; }
  const std::filesystem::path& target() const { return target_; }
  /// Renames the temporary file over the target; throws RuntimeError when that fails or when the
  /// temporary file was never written.
  void commit();

 private:
  std::filesystem::path target_;
  std::filesystem::path temp_;
  bool committed_ = false;
};

/// The extension of `path` in lower case, counting ".nii.gz"-style double extensions as one
/// (".gz" alone is not a format): "a/B.NII.GZ" gives ".nii.gz", "c.mha" gives ".mha".
std::string lower_extension(const std::filesystem::path& path);

/// Writes `text` to `path` atomically (temporary file, then rename).
void write_text_file(const std::filesystem::path& path, const std::string& text);

}  // namespace vasculab
