// A small RAII wrapper over the SQLite C API in the SQLiteCpp style: Database
// owns one connection, Statement one prepared statement, Transaction one BEGIN IMMEDIATE ...
// COMMIT. Every SQLite failure becomes a granq::server::StoreError whose message carries
// sqlite3_errmsg and the SQL that failed.
// Thread-safety: none of these classes is thread-safe. The connection is opened with
// SQLITE_OPEN_NOMUTEX, so a Database and every Statement and Transaction made from it must be
// used by one thread at a time (JobStore serialises them with its mutex).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "store/job_store.h"  // StoreError

struct sqlite3;
struct sqlite3_stmt;

namespace granq::server::sqlite {

// Bytes bound or read as a BLOB (as opposed to std::string_view, which binds as TEXT).
struct Blob {
  std::string_view bytes;
};

// One read-write connection: WAL journal, synchronous=FULL, foreign keys on, 5 s busy timeout.
class Database {
 public:
  static constexpr int kBusyTimeoutMs = 5000;

  // Opens or creates the file and applies the pragmas above. Throws StoreError, also when the
  // file exists but is not a SQLite database.
  explicit Database(const std::filesystem::path& path);

  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  Database(Database&&) noexcept = default;
  Database& operator=(Database&&) noexcept = default;
  ~Database() = default;

  // Runs one or more ';'-separated statements that return no rows of interest. Throws StoreError.
  void Exec(std::string_view sql);

  // Runs a single statement and returns column 0 of its first row (NULL or no row gives 0 / "").
  int64_t QueryInt64(std::string_view sql);
  std::string QueryText(std::string_view sql);

  // Rows changed by the most recent INSERT, UPDATE or DELETE on this connection.
  int64_t Changes() const;

  sqlite3* handle() const { return db_.get(); }

 private:
  struct Closer {
    void operator()(sqlite3* db) const noexcept;
  };
  std::unique_ptr<sqlite3, Closer> db_;
};

// One prepared statement, finalized in the destructor. Bind indices start at 1 and column
// indices at 0, as in the C API. Values from Column* accessors are valid until the next Step or
// Reset.
class Statement {
 public:
  // Prepares exactly one SQL statement (trailing statements are an error). Throws StoreError.
  Statement(const Database& db, std::string_view sql);

  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement(Statement&&) noexcept;
  Statement& operator=(Statement&&) noexcept;
  ~Statement();

  void Bind(int index, int64_t value);
  void Bind(int index, int value) { Bind(index, static_cast<int64_t>(value)); }
  void Bind(int index, double value);
  void Bind(int index, std::string_view text);  // TEXT, copied
  void Bind(int index, Blob blob);              // BLOB, not copied: valid until Reset
  void BindNull(int index);

  // Advances to the next row: true if a row is available, false when done. Throws StoreError.
  bool Step();
  // Runs a statement that returns no rows (INSERT, UPDATE, DELETE, DDL). Throws StoreError.
  void Execute();

  bool ColumnIsNull(int column) const;
  int64_t ColumnInt64(int column) const;
  int ColumnInt(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  std::string_view ColumnBlob(int column) const;

  // Rewinds the statement and clears its bindings so it can be reused. Never throws: an error
  // from the last Step has already been thrown by Step.
  void Reset() noexcept;

  const std::string& sql() const { return sql_; }

 private:
  [[noreturn]] void Fail(int rc) const;
  void CheckBind(int rc) const;

  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
  std::string sql_;
};

// Resets a (cached) statement when it leaves scope, even by an exception, so that no statement
// is left half-stepped holding a read snapshot.
class ScopedReset {
 public:
  explicit ScopedReset(Statement& statement) : statement_(statement) {}
  ScopedReset(const ScopedReset&) = delete;
  ScopedReset& operator=(const ScopedReset&) = delete;
  ~ScopedReset() { statement_.Reset(); }

 private:
  Statement& statement_;
};

// BEGIN IMMEDIATE (takes the write lock at once, so a busy database fails or waits here rather
// than at the first write); rolled back in the destructor unless Commit() succeeded.
class Transaction {
 public:
  explicit Transaction(Database& db);
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction();

  // Throws StoreError; the transaction then still rolls back in the destructor.
  void Commit();

 private:
  Database& db_;
  bool done_ = false;
};

}  // namespace granq::server::sqlite
