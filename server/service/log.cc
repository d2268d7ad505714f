#include "service/log.h"

#include <sys/time.h>

#include <algorithm>
#include <atomic>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <mutex>

namespace granq::server {
namespace {

std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};

const char* Name(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return "DEBUG";
    case LogLevel::kInfo:
      return "INFO ";
    case LogLevel::kWarning:
      return "WARN ";
    case LogLevel::kError:
      break;
  }
  return "ERROR";
}

// syslog priorities (sd-daemon(3)): debug 7, info 6, warning 4, error 3.
int Priority(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return 7;
    case LogLevel::kInfo:
      return 6;
    case LogLevel::kWarning:
      return 4;
    case LogLevel::kError:
      break;
  }
  return 3;
}

}  // namespace

std::optional<LogLevel> ParseLogLevel(std::string_view name) {
  if (name == "debug") return LogLevel::kDebug;
  if (name == "info") return LogLevel::kInfo;
  if (name == "warning" || name == "warn") return LogLevel::kWarning;
  if (name == "error") return LogLevel::kError;
  return std::nullopt;
}

void SetLogLevel(LogLevel level) { g_level = static_cast<int>(level); }

bool LogEnabled(LogLevel level) { return static_cast<int>(level) >= g_level.load(); }

void Log(LogLevel level, const char* format, ...) {
  if (!LogEnabled(level)) return;
  static const bool journald = std::getenv("JOURNAL_STREAM") != nullptr;
  timeval now{};
  gettimeofday(&now, nullptr);
  std::tm utc{};
  gmtime_r(&now.tv_sec, &utc);
  char line[2048];
  int n = 0;
  if (journald) n = std::snprintf(line, sizeof line, "<%d>", Priority(level));
  n += static_cast<int>(std::strftime(line + n, sizeof line - n, "%Y-%m-%dT%H:%M:%S", &utc));
  n += std::snprintf(line + n, sizeof line - n, ".%03dZ %s ", static_cast<int>(now.tv_usec / 1000),
                     Name(level));
  va_list args;
  va_start(args, format);
  const int body = std::vsnprintf(line + n, sizeof line - n - 1, format, args);
  va_end(args);
  n = body < 0 ? n : std::min<int>(n + body, static_cast<int>(sizeof line) - 2);
  line[n++] = '\n';
  static std::mutex mutex;
  std::lock_guard lock(mutex);
  std::fwrite(line, 1, static_cast<size_t>(n), stderr);
  std::fflush(stderr);
}

}  // namespace granq::server
