#include "service/run_executor.h"

#include <google/protobuf/util/time_util.h>

#include <chrono>

namespace granq::server {

google::protobuf::Timestamp WallClockNow() {
  return google::protobuf::util::TimeUtil::NanosecondsToTimestamp(
      std::chrono::duration_cast<std::chrono::nanoseconds>(
          std::chrono::system_clock::now().time_since_epoch())
          .count());
}

std::string RunErrorMessage(const std::exception& e) {
  if (const auto* store = dynamic_cast<const StoreError*>(&e); store && store->sqlite_code() != 0) {
    return "job database error: " + store->reason();
  }
  return e.what();
}

const char* CoulombMethodName(granq::v1::CoulombMethod method) {
  const bool known =
      granq::v1::CoulombMethod_IsValid(method) && method != granq::v1::COULOMB_METHOD_UNSPECIFIED;
  return granq::v1::CoulombMethod_Name(known ? method : granq::v1::MINIMUM_IMAGE).c_str();
}

}  // namespace granq::server
