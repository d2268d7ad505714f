#include "service/auth.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

#include "store/job_store.h"

namespace granq::server {
namespace {

bool ValidUser(const std::string& user) {
  if (user.empty() || user.size() > 64) return false;
  for (char c : user) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-' && c != '.') {
      return false;
    }
  }
  return true;
}

bool ValidHash(const std::string& hash) {
  if (hash.size() != 64) return false;
  for (char c : hash) {
    if (!std::isdigit(static_cast<unsigned char>(c)) && (c < 'a' || c > 'f')) return false;
  }
  return true;
}

}  // namespace

std::map<std::string, Caller> Authenticator::Parse(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("cannot read tokens file " + file.string());
  std::map<std::string, Caller> table;
  std::map<std::string, int> line_of_hash;
  bool no_tokens = false;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const auto hash_mark = line.find('#');
    if (hash_mark != std::string::npos) line.erase(hash_mark);
    std::istringstream fields(line);
    std::string user, role, hash, extra;
    if (!(fields >> user)) continue;  // blank or comment
    const std::string where = file.string() + ":" + std::to_string(number) + ": ";
    if (user == "no-tokens" && !(fields >> role)) {
      no_tokens = true;
      continue;
    }
    if (!(fields >> role >> hash) || (fields >> extra)) {
      throw std::runtime_error(where + "expected USER ROLE SHA256HEX (or no-tokens alone)");
    }
    if (!ValidUser(user)) {
      throw std::runtime_error(where + "user '" + user +
                               "': 1-64 characters of letters, digits, '_', '-', '.'");
    }
    if (role != "user" && role != "admin") {
      throw std::runtime_error(where + "role '" + role + "': must be user or admin");
    }
    if (!ValidHash(hash)) {
      throw std::runtime_error(where + "SHA-256 must be 64 lower-case hex digits");
    }
    if (const auto seen = line_of_hash.find(hash); seen != line_of_hash.end()) {
      const Caller& first = table[hash];
      throw std::runtime_error(where + "the same token hash as line " +
                               std::to_string(seen->second) + " (" + first.user + " " +
                               (first.admin ? "admin" : "user") + " there, " + user + " " + role +
                               " here); a token must be listed once");
    }
    line_of_hash[hash] = number;
    table[hash] = Caller{user, role == "admin"};
  }
  if (no_tokens && !table.empty()) {
    throw std::runtime_error(file.string() + ": says no-tokens but lists " +
                             std::to_string(table.size()) + " token(s)");
  }
  if (!no_tokens && table.empty()) {
    throw std::runtime_error(file.string() +
                             " lists no tokens (an emptied or truncated file?): add one with "
                             "`granqd add-token USER --tokens FILE`, or write the line no-tokens "
                             "to let nobody in on purpose");
  }
  return table;
}

Authenticator::Authenticator(std::filesystem::path tokens_file)
    : tokens_file_(std::move(tokens_file)), by_hash_(Parse(tokens_file_)) {}

Status Authenticator::Reload() {
  try {
    auto table = Parse(tokens_file_);
    std::lock_guard lock(mutex_);
    if (table != by_hash_) {
      by_hash_ = std::move(table);
      ++generation_;
    }
    return Status::Ok();
  } catch (const std::exception& e) {
    return {StatusCode::kInvalidArgument, e.what()};
  }
}

size_t Authenticator::size() const {
  std::lock_guard lock(mutex_);
  return by_hash_.size();
}

Result<Caller> Authenticator::Authenticate(const std::string& authorization) const {
  if (!enabled()) return Caller{"local", true};
  constexpr std::string_view kBearer = "Bearer ";
  if (authorization.rfind(kBearer, 0) != 0 || authorization.size() == kBearer.size()) {
    return Status{StatusCode::kUnauthenticated,
                  "missing credentials: send 'authorization: Bearer TOKEN' (granq --token or "
                  "GRANQ_TOKEN)"};
  }
  const std::string hash = Sha256Hex(std::string_view(authorization).substr(kBearer.size()));
  std::lock_guard lock(mutex_);
  const auto it = by_hash_.find(hash);
  if (it == by_hash_.end()) return Status{StatusCode::kUnauthenticated, "unknown token"};
  return it->second;
}

std::string Authenticator::AddToken(const std::filesystem::path& tokens_file,
                                    const std::string& user, bool admin) {
  if (!ValidUser(user) || user == "no-tokens") {
    throw std::runtime_error("user '" + user +
                             "': 1-64 characters of letters, digits, '_', '-', '.' (and not "
                             "no-tokens, the file's word for none)");
  }
  std::random_device device;
  std::string token = "gq_";
  static constexpr char kHex[] = "0123456789abcdef";
  for (int i = 0; i < 32; ++i) {
    const unsigned byte = device() & 0xff;
    token += kHex[byte >> 4];
    token += kHex[byte & 15];
  }
  // Owner-only permissions: the file names who may use the node. Never through a link, which
  // could point the hash (and the mode change) at a file of someone else's choosing.
  struct stat link {};
  if (::lstat(tokens_file.c_str(), &link) == 0 && !S_ISREG(link.st_mode)) {
    throw std::runtime_error(
        "tokens file " + tokens_file.string() +
        (S_ISLNK(link.st_mode) ? " is a symbolic link" : " is not a regular file") +
        "; refusing to write through it");
  }
  const int fd = ::open(tokens_file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0600);
  if (fd < 0) {
    throw std::runtime_error("cannot write tokens file " + tokens_file.string() + ": " +
                             std::strerror(errno));
  }
  struct stat opened {};
  if (::fstat(fd, &opened) != 0 || !S_ISREG(opened.st_mode) || ::fchmod(fd, 0600) != 0) {
    ::close(fd);
    throw std::runtime_error("tokens file " + tokens_file.string() +
                             ": not a regular file, or its mode cannot be set to 0600");
  }
  // The file as it is: a "no-tokens" line goes (the file lists a token now), and the new line
  // starts on a line of its own.
  std::string content;
  char buffer[4096];
  for (ssize_t n; (n = ::read(fd, buffer, sizeof buffer)) > 0;) content.append(buffer, n);
  std::string kept;
  bool dropped = false;
  std::istringstream lines(content);
  for (std::string text; std::getline(lines, text);) {
    std::istringstream fields(text.substr(0, text.find('#')));
    std::string first, more;
    if (fields >> first && first == "no-tokens" && !(fields >> more)) {
      dropped = true;
      continue;
    }
    kept += text + "\n";
  }
  const std::string line = user + " " + (admin ? "admin" : "user") + " " + Sha256Hex(token) + "\n";
  bool ok = true;
  if (dropped) {
    kept += line;
    ok = ::ftruncate(fd, 0) == 0 &&
         ::pwrite(fd, kept.data(), kept.size(), 0) == static_cast<ssize_t>(kept.size());
  } else {
    const std::string append = (!content.empty() && content.back() != '\n' ? "\n" : "") + line;
    ok = ::pwrite(fd, append.data(), append.size(), static_cast<off_t>(content.size())) ==
         static_cast<ssize_t>(append.size());
  }
  ok = ok && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok) throw std::runtime_error("cannot write tokens file " + tokens_file.string());
  return token;
}

}  // namespace granq::server
