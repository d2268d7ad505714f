// The operator log: level names, the level filter, and the line format on stderr (UTC time with
// milliseconds and 'Z', the padded level name, the message, one newline), whole lines even when
// long or written from several threads.
#include "service/log.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <ctime>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace granq::server {
namespace {

using testing::internal::CaptureStderr;
using testing::internal::GetCapturedStderr;

// "<6>" first under journald (JOURNAL_STREAM set), then the time.
const char kTime[] =
    R"((?:<[0-9]>)?([0-9]{4})-([0-9]{2})-([0-9]{2})T([0-9]{2}):([0-9]{2}):([0-9]{2})\.[0-9]{3}Z )";

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

class LogTest : public ::testing::Test {
 protected:
  void TearDown() override { SetLogLevel(LogLevel::kInfo); }
};

TEST_F(LogTest, ParsesTheLevelNames) {
  EXPECT_EQ(ParseLogLevel("debug"), LogLevel::kDebug);
  EXPECT_EQ(ParseLogLevel("info"), LogLevel::kInfo);
  EXPECT_EQ(ParseLogLevel("warning"), LogLevel::kWarning);
  EXPECT_EQ(ParseLogLevel("warn"), LogLevel::kWarning);
  EXPECT_EQ(ParseLogLevel("error"), LogLevel::kError);
  for (const char* name : {"", "INFO", "Warning", "verbose", "info ", "err"}) {
    EXPECT_FALSE(ParseLogLevel(name).has_value()) << '"' << name << '"';
  }
}

TEST_F(LogTest, LogEnabledFollowsTheLevel) {
  SetLogLevel(LogLevel::kWarning);
  EXPECT_FALSE(LogEnabled(LogLevel::kDebug));
  EXPECT_FALSE(LogEnabled(LogLevel::kInfo));
  EXPECT_TRUE(LogEnabled(LogLevel::kWarning));
  EXPECT_TRUE(LogEnabled(LogLevel::kError));
  SetLogLevel(LogLevel::kDebug);
  EXPECT_TRUE(LogEnabled(LogLevel::kDebug));
  SetLogLevel(LogLevel::kError);
  EXPECT_FALSE(LogEnabled(LogLevel::kWarning));
  EXPECT_TRUE(LogEnabled(LogLevel::kError));
}

TEST_F(LogTest, ALineHasTheUtcTimeTheLevelAndTheMessage) {
  SetLogLevel(LogLevel::kInfo);
  const std::time_t before = std::time(nullptr);
  CaptureStderr();
  Log(LogLevel::kInfo, "run %s (owner %s) started: N = %lld", "r1a2b", "alice", 4000LL);
  const std::string out = GetCapturedStderr();
  const std::time_t after = std::time(nullptr);
  std::smatch match;
  ASSERT_TRUE(
      std::regex_match(out, match,
                       std::regex(std::string("^") + kTime +
                                  "INFO  run r1a2b \\(owner alice\\) started: N = 4000\n$")))
      << out;
  // The time is now, in UTC.
  std::tm utc{};
  utc.tm_year = std::stoi(match[1]) - 1900;
  utc.tm_mon = std::stoi(match[2]) - 1;
  utc.tm_mday = std::stoi(match[3]);
  utc.tm_hour = std::stoi(match[4]);
  utc.tm_min = std::stoi(match[5]);
  utc.tm_sec = std::stoi(match[6]);
  const std::time_t stamped = timegm(&utc);
  EXPECT_GE(stamped, before);
  EXPECT_LE(stamped, after);
}

TEST_F(LogTest, EachLevelHasItsName) {
  SetLogLevel(LogLevel::kDebug);
  CaptureStderr();
  Log(LogLevel::kDebug, "d");
  Log(LogLevel::kInfo, "i");
  Log(LogLevel::kWarning, "w");
  Log(LogLevel::kError, "e");
  const auto lines = Lines(GetCapturedStderr());
  ASSERT_EQ(lines.size(), 4u);
  const char* expected[] = {"DEBUG d", "INFO  i", "WARN  w", "ERROR e"};
  for (size_t k = 0; k < 4; ++k) {
    EXPECT_TRUE(
        std::regex_match(lines[k], std::regex(std::string("^") + kTime + expected[k] + "$")))
        << lines[k];
  }
}

TEST_F(LogTest, LinesBelowTheLevelAreDropped) {
  SetLogLevel(LogLevel::kWarning);
  CaptureStderr();
  Log(LogLevel::kDebug, "debug %d", 1);
  Log(LogLevel::kInfo, "info %d", 2);
  Log(LogLevel::kWarning, "warning %d", 3);
  Log(LogLevel::kError, "error %d", 4);
  const auto lines = Lines(GetCapturedStderr());
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_TRUE(std::regex_match(lines[0], std::regex(std::string("^") + kTime + "WARN  warning 3$")))
      << lines[0];
  EXPECT_TRUE(std::regex_match(lines[1], std::regex(std::string("^") + kTime + "ERROR error 4$")))
      << lines[1];

  SetLogLevel(LogLevel::kError);
  CaptureStderr();
  Log(LogLevel::kWarning, "dropped");
  EXPECT_EQ(GetCapturedStderr(), "");

  SetLogLevel(LogLevel::kInfo);
  CaptureStderr();
  Log(LogLevel::kDebug, "dropped");
  Log(LogLevel::kInfo, "kept");
  const auto info = Lines(GetCapturedStderr());
  ASSERT_EQ(info.size(), 1u);
  EXPECT_TRUE(std::regex_match(info[0], std::regex(std::string("^") + kTime + "INFO  kept$")))
      << info[0];
}

TEST_F(LogTest, AVeryLongMessageIsCutToOneLine) {
  const std::string body(5000, 'x');
  CaptureStderr();
  Log(LogLevel::kError, "%s", body.c_str());
  Log(LogLevel::kInfo, "next");
  const std::string out = GetCapturedStderr();
  const auto lines = Lines(out);
  ASSERT_EQ(lines.size(), 2u) << out.substr(0, 200);
  EXPECT_TRUE(std::regex_match(lines[0], std::regex(std::string("^") + kTime + "ERROR x+$")));
  EXPECT_GT(lines[0].size(), 1000u);
  EXPECT_LT(lines[0].size(), body.size());
  EXPECT_TRUE(std::regex_match(lines[1], std::regex(std::string("^") + kTime + "INFO  next$")))
      << lines[1];
}

TEST_F(LogTest, LinesFromSeveralThreadsStayWhole) {
  constexpr int kThreads = 4, kLines = 50;
  CaptureStderr();
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([t] {
      for (int k = 0; k < kLines; ++k) Log(LogLevel::kInfo, "thread %d line %d %s", t, k, "....");
    });
  }
  for (auto& thread : threads) thread.join();
  const auto lines = Lines(GetCapturedStderr());
  ASSERT_EQ(lines.size(), static_cast<size_t>(kThreads * kLines));
  const std::regex whole(std::string("^") + kTime + "INFO  thread [0-9] line [0-9]+ \\.\\.\\.\\.$");
  for (const auto& line : lines) EXPECT_TRUE(std::regex_match(line, whole)) << line;
}

}  // namespace
}  // namespace granq::server
