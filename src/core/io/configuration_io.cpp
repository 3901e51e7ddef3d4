#include "configuration_io.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "../scene.hpp"

namespace densus {
namespace {

// ---------------------------------------------------------------------------------------------
// Reading

std::vector<std::string> splitFields(const std::string& line) {
  std::vector<std::string> fields;
  const char* whitespace = " \t\r\v\f";  // '\r' too, so files with CRLF line ends are accepted
  std::size_t begin = line.find_first_not_of(whitespace);
  while (begin != std::string::npos) {
    const std::size_t end = line.find_first_of(whitespace, begin);
    fields.push_back(line.substr(begin, end - begin));
    begin = line.find_first_not_of(whitespace, end);
  }
  return fields;
}

// Blank lines and comment lines ('#' as the first non-blank character) carry no data.
bool isData(const std::vector<std::string>& fields) {
  return !fields.empty() && fields.front().front() != '#';
}

// Locale-independent, whole-token parses (std::from_chars rejects "1.5abc" and "1,5").
std::optional<double> parseReal(const std::string& token) {
  const char* first = token.data();
  const char* last = first + token.size();
  if (first != last && *first == '+') ++first;  // printf never writes it, but people do
  double value = 0;
  const auto [end, ec] = std::from_chars(first, last, value);
  if (ec != std::errc() || end != last) return std::nullopt;
  return value;
}

std::optional<long long> parseInteger(const std::string& token) {
  const char* first = token.data();
  const char* last = first + token.size();
  if (first != last && *first == '+') ++first;
  long long value = 0;
  const auto [end, ec] = std::from_chars(first, last, value);
  if (ec != std::errc() || end != last) return std::nullopt;
  return value;
}

std::string formatNumber(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.15g", value);
  return buffer;
}

// Where a message points: "path:LINE: what" (prefix "particle k: " for particle lines).
struct Location {
  const std::string& path;
  int line;
  std::string subject;  // "header" or "particle 3"

  [[noreturn]] void fail(const std::string& what) const {
    throw InputError(path + ":" + std::to_string(line) + ": " + subject + ": " + what);
  }

  double real(const std::string& field, const std::string& token) const {
    const std::optional<double> value = parseReal(token);
    if (!value) fail(field + " = '" + quotedExcerpt(token) + "' is not a number; expected a finite real number");
    if (!std::isfinite(*value))
      fail(field + " = " + token + " is not finite; expected a finite real number");
    return *value;
  }

  long long integer(const std::string& field, const std::string& token,
                    const std::string& allowed) const {
    const std::optional<long long> value = parseInteger(token);
    if (!value) fail(field + " = '" + quotedExcerpt(token) + "' is not an integer; expected " + allowed);
    return *value;
  }
};

struct Header {
  int count = 0;
  double Lx = 0, Ly = 0, Lz = 0, shift = 0;
};

Header parseHeader(const Location& at, const std::vector<std::string>& fields) {
  if (fields.size() != 5) {
    at.fail("expected 5 fields 'N Lx Ly Lz shift', found " + std::to_string(fields.size()));
  }
  const std::string countAllowed = "an integer N >= 1";
  const long long count = at.integer("N", fields[0], countAllowed);
  if (count < 1 || count > std::numeric_limits<int>::max()) {
    at.fail("N = " + fields[0] + " is out of range; expected " + countAllowed);
  }
  Header header;
  header.count = static_cast<int>(count);
  header.Lx = at.real("Lx", fields[1]);
  header.Ly = at.real("Ly", fields[2]);
  header.Lz = at.real("Lz", fields[3]);
  header.shift = at.real("shift", fields[4]);
  if (header.Lx <= 0) at.fail("Lx = " + fields[1] + " must be > 0");
  if (header.Ly != header.Lx || header.Lz != header.Lx) {
    at.fail("the box must be cubic (Lx = Ly = Lz); found Lx = " + fields[1] +
            ", Ly = " + fields[2] + ", Lz = " + fields[3]);
  }
  if (header.shift < 0 || header.shift >= header.Lx) {
    at.fail("shift = " + fields[4] +
            " is outside the allowed range 0 <= shift < L = " + formatNumber(header.Lx));
  }
  return header;
}

void parseParticle(const Location& at, const std::vector<std::string>& fields, int index,
                   const Header& header, TextConfiguration& config) {
  if (fields.size() != 5) {
    at.fail("expected 5 fields 'x y z radius partner', found " + std::to_string(fields.size()));
  }
  const char* axes[3] = {"x", "y", "z"};
  double coordinate[3];
  for (int k = 0; k < 3; ++k) {
    coordinate[k] = at.real(axes[k], fields[k]);
    if (coordinate[k] < 0 || coordinate[k] >= header.Lx) {
      at.fail(std::string(axes[k]) + " = " + fields[k] + " is outside the box; expected 0 <= " +
              axes[k] + " < L = " + formatNumber(header.Lx));
    }
  }
  const double radius = at.real("radius", fields[3]);
  if (radius <= 0) at.fail("radius = " + fields[3] + " must be > 0");

  const std::string partnerAllowed = "-1 (no partner) or a particle index in [0, " +
                                     std::to_string(header.count - 1) + "] other than " +
                                     std::to_string(index);
  const long long partner = at.integer("partner", fields[4], partnerAllowed);
  if (partner < -1 || partner >= header.count || partner == index) {
    at.fail("partner = " + fields[4] + " is not allowed; expected " + partnerAllowed);
  }
  config.position.push_back({coordinate[0], coordinate[1], coordinate[2]});
  config.radius.push_back(radius);
  config.partner.push_back(static_cast<int>(partner));
}

// Dimer partners must name each other; reported at the first particle whose partner disagrees.
void checkPartnersMutual(const std::string& path, const TextConfiguration& config,
                         const std::vector<int>& lineOf) {
  for (std::size_t i = 0; i < config.partner.size(); ++i) {
    const int j = config.partner[i];
    if (j < 0 || config.partner[j] == static_cast<int>(i)) continue;
    throw InputError(path + ":" + std::to_string(lineOf[i]) + ": particle " + std::to_string(i) +
                     ": partner = " + std::to_string(j) + ", but particle " + std::to_string(j) +
                     " (line " + std::to_string(lineOf[j]) + ") has partner = " +
                     std::to_string(config.partner[j]) + "; dimer partners must be mutual");
  }
}

// ---------------------------------------------------------------------------------------------
// Writing

std::string formatExact(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.17g", value);  // 17 digits: every double round-trips
  return buffer;
}

std::string errnoText() { return std::strerror(errno); }

[[noreturn]] void failSystem(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": " + what + ": " + errnoText());
}

InputError alreadyExists(const std::string& path) {
  return InputError(path +
                    ": file already exists; refusing to overwrite it");
}

// A temporary file next to the target, removed again unless it was published.
class TemporaryFile {
 public:
  explicit TemporaryFile(const std::string& target) {
    const std::filesystem::path targetPath(target);
    const std::filesystem::path dir =
        targetPath.has_parent_path() ? targetPath.parent_path() : std::filesystem::path(".");
    // Same directory as the target: rename(2) is atomic only within one file system.
    name_ = (dir / ("." + targetPath.filename().string() + ".tmp.XXXXXX")).string();
    fd_ = ::mkstemp(name_.data());
    if (fd_ < 0) failSystem(target, "cannot create a temporary file in '" + dir.string() + "'");
    // mkstemp creates the file private (0600); outputs should be readable like any other file.
    ::fchmod(fd_, 0644);
  }
  ~TemporaryFile() {
    if (fd_ >= 0) ::close(fd_);
    if (!name_.empty()) ::unlink(name_.c_str());
  }
  TemporaryFile(const TemporaryFile&) = delete;
  TemporaryFile& operator=(const TemporaryFile&) = delete;

  const std::string& name() const { return name_; }

  // Writes everything, then fsync + close so that a crash after the rename cannot leave an
  // empty file behind the new name.
  void writeAndClose(const std::string& content, const std::string& target) {
    const char* data = content.data();
    std::size_t left = content.size();
    while (left > 0) {
      const ssize_t written = ::write(fd_, data, left);
      if (written < 0) {
        if (errno == EINTR) continue;
        failSystem(target, "cannot write temporary file '" + name_ + "'");
      }
      data += written;
      left -= static_cast<std::size_t>(written);
    }
    if (::fsync(fd_) != 0) failSystem(target, "cannot sync temporary file '" + name_ + "'");
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0) failSystem(target, "cannot close temporary file '" + name_ + "'");
  }

  void released() { name_.clear(); }  // it now lives under the target's name (or is gone)

 private:
  std::string name_;
  int fd_ = -1;
};

// Publishes the temporary file as `target` without ever replacing an existing file: link(2)
// fails with EEXIST atomically, unlike an exists-check followed by rename.
void publishWithoutReplacing(TemporaryFile& tmp, const std::string& target) {
  if (::link(tmp.name().c_str(), target.c_str()) == 0) return;  // tmp is unlinked by its dtor
  if (errno == EEXIST) throw alreadyExists(target);
  const bool noHardLinks = errno == EPERM || errno == EOPNOTSUPP || errno == ENOSYS;
  if (!noHardLinks) failSystem(target, "cannot create file");
  // File systems without hard links (some network and FUSE mounts): check, then rename.
  std::error_code ec;
  if (std::filesystem::exists(std::filesystem::symlink_status(target, ec))) {
    throw alreadyExists(target);
  }
  if (std::rename(tmp.name().c_str(), target.c_str()) != 0)
    failSystem(target, "cannot create file");
  tmp.released();
}

}  // namespace

TextConfiguration readConfiguration(const std::string& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (std::filesystem::exists(status) && !std::filesystem::is_regular_file(status))
    throw InputError(path + ": not a regular file (a directory, device, FIFO or socket); expected a text configuration");
  std::ifstream in(path);
  if (!in) {
    throw InputError(path + ": cannot open configuration file: " + errnoText());
  }
  TextConfiguration config;
  std::optional<Header> header;
  int headerLine = 0;
  std::vector<int> lineOf;  // line number of each particle, for the mutual-partner message
  int lineNumber = 0;
  std::string line;
  while (std::getline(in, line)) {
    ++lineNumber;
    const std::vector<std::string> fields = splitFields(line);
    if (!isData(fields)) continue;
    if (!header) {
      header = parseHeader({path, lineNumber, "header"}, fields);
      headerLine = lineNumber;
      continue;
    }
    const int index = static_cast<int>(config.position.size());
    if (index == header->count) {
      throw InputError(path + ":" + std::to_string(lineNumber) +
                       ": unexpected data after the N = " + std::to_string(header->count) +
                       " particle lines declared in the header (line " +
                       std::to_string(headerLine) + "); only comments and blank lines may follow");
    }
    parseParticle({path, lineNumber, "particle " + std::to_string(index)}, fields, index, *header,
                  config);
    lineOf.push_back(lineNumber);
    config.line.push_back(lineNumber);
  }
  if (in.bad()) throw InputError(path + ": cannot read configuration file: " + errnoText());
  if (!header) {
    throw InputError(path +
                     ": no header line 'N Lx Ly Lz shift' (the file is empty or has only "
                     "comments)");
  }
  const std::size_t found = config.position.size();
  if (found < static_cast<std::size_t>(header->count)) {
    throw InputError(path + ":" + std::to_string(lineNumber) + ": file ends after " +
                     std::to_string(found) + " of the N = " + std::to_string(header->count) +
                     " particle lines declared in the header (line " + std::to_string(headerLine) +
                     "); the file is truncated");
  }
  checkPartnersMutual(path, config, lineOf);
  config.Lx = header->Lx;
  config.Ly = header->Ly;
  config.Lz = header->Lz;
  config.shift = header->shift;
  return config;
}

void writeConfiguration(const std::string& path, const TextConfiguration& config, bool overwrite,
                        const std::string& comment) {
  const std::size_t n = config.position.size();
  if (n == 0 || config.radius.size() != n || config.partner.size() != n) {
    throw std::invalid_argument("writeConfiguration(" + path +
                                "): position, radius and partner must have the same, non-zero "
                                "length");
  }
  std::string text;
  std::istringstream commentLines(comment);
  for (std::string line; std::getline(commentLines, line);) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    text += line.empty() ? "#\n" : "# " + line + "\n";
  }
  text += std::to_string(n) + " " + formatExact(config.Lx) + " " + formatExact(config.Ly) + " " +
          formatExact(config.Lz) + " " + formatExact(config.shift) + "\n";
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3& r = config.position[i];
    text += formatExact(r.x) + " " + formatExact(r.y) + " " + formatExact(r.z) + " " +
            formatExact(config.radius[i]) + " " + std::to_string(config.partner[i]) + "\n";
  }
  writeFileAtomically(path, text, overwrite);
}

void writeFileAtomically(const std::string& path, const std::string& content, bool overwrite) {
  std::error_code ec;
  // Checked before anything is written, so that a refused write costs nothing.
  const std::filesystem::file_status existing = std::filesystem::symlink_status(path, ec);
  if (std::filesystem::exists(existing)) {
    if (!overwrite) throw alreadyExists(path);
    // rename(2) would replace a device or FIFO node with a plain file.
    if (!std::filesystem::is_regular_file(existing) && !std::filesystem::is_symlink(existing)) {
      throw InputError(path + ": exists and is not a regular file; refusing to replace it");
    }
  }
  TemporaryFile tmp(path);
  tmp.writeAndClose(content, path);
  if (!overwrite) {
    publishWithoutReplacing(tmp, path);
    return;
  }
  if (std::rename(tmp.name().c_str(), path.c_str()) != 0) {
    failSystem(path, "cannot replace file");
  }
  tmp.released();
}

}  // namespace densus
