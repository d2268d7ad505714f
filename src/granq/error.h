// Engine exceptions: broken invariants or resource failures at setup or I/O, never in the hot
// path. Bad user input is reported as FieldError lists by the spec layer before an engine exists.
#pragma once

#include <stdexcept>
#include <string>

namespace granq {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The config asks for something the engine cannot do (e.g. a placement that cannot be found).
class ConfigError : public Error {
 public:
  using Error::Error;
};

// A checkpoint that is damaged, of another version, or of another run.
class CheckpointError : public Error {
 public:
  using Error::Error;
};

// A file that cannot be read, written or parsed. error_number is the errno of a failed system
// call (0 for a file whose content is wrong), so that a caller can tell a full disk (ENOSPC)
// from a bad file.
class IoError : public Error {
 public:
  explicit IoError(const std::string& message, int error_number = 0)
      : Error(message), error_number_(error_number) {}
  int error_number() const { return error_number_; }

 private:
  int error_number_;
};

}  // namespace granq
