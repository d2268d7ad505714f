// The engine knows nothing of the service: no source under src/ includes gRPC, protobuf or
// SQLite: the service links the engine, never the other way round.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <string>

TEST(EngineDependencies, NoServiceHeadersUnderSrc) {
  const std::regex forbidden(
      R"(#\s*include\s*[<"](grpc|grpcpp|google/protobuf|sqlite3)[^>"]*[>"])");
  int files = 0;
  for (const auto& entry :
       std::filesystem::recursive_directory_iterator(std::string(GRANQ_SOURCE_DIR) + "/src")) {
    if (!entry.is_regular_file()) continue;
    const auto ext = entry.path().extension();
    if (ext != ".h" && ext != ".cc") continue;
    ++files;
    std::ifstream in(entry.path());
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
      ++number;
      EXPECT_FALSE(std::regex_search(line, forbidden))
          << entry.path() << ":" << number << ": " << line;
    }
  }
  EXPECT_GT(files, 10);
}
