// granqd's operator log: one line per event, "2026-12-17T11:45:59.123Z INFO  run r1a2b started
// ...", on stderr (journald under systemd: with JOURNAL_STREAM set, each line also starts with
// its syslog priority "<6>", so that `journalctl -p warning` filters by level). Lines below the
// configured level are dropped. Thread-safe: each line is written whole.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace granq::server {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3 };

// "debug", "info", "warning" (or "warn"), "error"; nullopt for anything else.
std::optional<LogLevel> ParseLogLevel(std::string_view name);
void SetLogLevel(LogLevel level);
bool LogEnabled(LogLevel level);

// printf-style; the line gets the time, the level and a newline.
void Log(LogLevel level, const char* format, ...) __attribute__((format(printf, 2, 3)));

}  // namespace granq::server
