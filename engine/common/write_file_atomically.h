// The one way to replace a file so that a reader (or a crash) sees the old file or the whole new
// one, never a part: artifacts, training checkpoints, the admin token file.
//
//   std::string why;
//   if (!WriteFileAtomically(out, doc.dump() + "\n", &why)) { std::cerr << why; return 1; }
//   WriteFileAtomically(token_file, token, &why, {.mode = 0600});  // owner only, any umask
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <functional>
#include <ostream>
#include <string>
#include <string_view>

namespace safetune {

struct AtomicWriteOptions {
  mode_t mode = 0644;  // the file's permissions, set whatever the umask
};

// Writes `bytes` to a new temporary file beside `path` (same directory, unique name, created
// with O_EXCL), sets its mode, fsyncs it and renames it over `path` (a symlink at `path` is
// replaced, never followed). False and *why (naming the file and the errno text) on any error,
// with the temporary removed and `path` untouched. `why` may be null.
bool WriteFileAtomically(const std::filesystem::path& path, std::string_view bytes,
                         std::string* why, AtomicWriteOptions options = {});

// The same for a writer that streams its output: `write` fills the stream and returns false
// when it could not produce the content (then nothing is written and *why says so).
bool WriteFileAtomically(const std::filesystem::path& path,
                         const std::function<bool(std::ostream& out)>& write, std::string* why,
                         AtomicWriteOptions options = {});

}  // namespace safetune
