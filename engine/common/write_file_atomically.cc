#include "engine/common/write_file_atomically.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>
#include <vector>

#include "engine/common/fail.h"

namespace safetune {

bool WriteFileAtomically(const std::filesystem::path& path, std::string_view bytes,
                         std::string* why, AtomicWriteOptions options) {
  const std::string target = path.string();
  std::vector<char> tmp(target.begin(), target.end());
  for (char c : std::string_view(".tmp.XXXXXX")) tmp.push_back(c);
  tmp.push_back('\0');
  const int fd = ::mkstemp(tmp.data());  // O_EXCL, mode 0600
  if (fd < 0) {
    return Fail(why, "cannot create a file next to " + target + ": " + std::strerror(errno));
  }
  const auto fail = [&](const std::string& what) {
    const std::string reason = std::strerror(errno);
    ::close(fd);
    ::unlink(tmp.data());
    return Fail(why, what + " " + target + ": " + reason);
  };
  if (::fchmod(fd, options.mode) != 0) return fail("cannot set the mode of");
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return fail("cannot write");
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) return fail("cannot fsync");
  if (::close(fd) != 0) {
    const std::string reason = std::strerror(errno);
    ::unlink(tmp.data());
    return Fail(why, "cannot close " + target + ": " + reason);
  }
  if (::rename(tmp.data(), target.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    ::unlink(tmp.data());
    return Fail(why, "cannot rename to " + target + ": " + reason);
  }
  return true;
}

bool WriteFileAtomically(const std::filesystem::path& path,
                         const std::function<bool(std::ostream& out)>& write, std::string* why,
                         AtomicWriteOptions options) {
  std::ostringstream out;
  if (!write(out) || !out) return Fail(why, "cannot produce the content of " + path.string());
  return WriteFileAtomically(path, out.view(), why, options);
}

}  // namespace safetune
