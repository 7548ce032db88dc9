#include "fuzz_util.h"

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

namespace mt::fuzz {

InputFile::InputFile(const uint8_t* data, std::size_t size, const std::string& suffix) {
  path_ = (std::filesystem::temp_directory_path() /
           ("mt-fuzz-" + std::to_string(::getpid()) + suffix))
              .string();
  const int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) {
    std::perror(path_.c_str());
    std::abort();  // not a finding: the harness cannot run
  }
  for (std::size_t done = 0; done < size;) {
    const ssize_t n = ::write(fd, data + done, size - done);
    if (n <= 0) {
      std::perror(path_.c_str());
      std::abort();
    }
    done += static_cast<std::size_t>(n);
  }
  ::close(fd);
}

InputFile::~InputFile() { ::unlink(path_.c_str()); }

}  // namespace mt::fuzz
