#include "store/sqlite.h"

#include <sqlite3.h>

#include <cctype>
#include <string>
#include <utility>

namespace granq::server::sqlite {
namespace {

[[noreturn]] void ThrowError(sqlite3* db, int rc, std::string_view sql) {
  // sqlite3_errmsg describes the most recent failure on this connection; without a connection
  // (failed open) only the generic text for the code is known.
  const std::string reason = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  std::string message = "sqlite: " + reason + " (code " + std::to_string(rc) + ") in: ";
  message += sql;
  throw StoreError(message, rc, reason);
}

bool OnlyWhitespaceOrSemicolons(std::string_view rest) {
  for (char c : rest) {
    if (c != ';' && std::isspace(static_cast<unsigned char>(c)) == 0) return false;
  }
  return true;
}

}  // namespace

}  // namespace granq::server::sqlite

namespace granq::server {

bool StoreError::storage_failure() const {
  switch (sqlite_code_ & 0xff) {  // the primary code of an extended one
    case SQLITE_FULL:
    case SQLITE_IOERR:
    case SQLITE_READONLY:
    case SQLITE_CANTOPEN:
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return true;
    default:
      return false;
  }
}

}  // namespace granq::server

namespace granq::server::sqlite {

void Database::Closer::operator()(sqlite3* db) const noexcept {
  // close_v2 defers the close until any statements still alive are finalized.
  sqlite3_close_v2(db);
}

Database::Database(const std::filesystem::path& path) {
  const std::string name = path.string();
  sqlite3* raw = nullptr;
  const int rc =
      sqlite3_open_v2(name.c_str(), &raw,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  db_.reset(raw);  // sqlite3_open_v2 may hand back a handle even when it fails
  if (rc != SQLITE_OK) ThrowError(raw, rc, "sqlite3_open_v2(\"" + name + "\")");
  sqlite3_extended_result_codes(raw, 1);

  // Before the pragmas, so that switching the journal mode waits for other connections.
  const int busy_rc = sqlite3_busy_timeout(raw, kBusyTimeoutMs);
  if (busy_rc != SQLITE_OK) ThrowError(raw, busy_rc, "sqlite3_busy_timeout");

  // The first statement reads the header, so a file that is not a database fails here
  // (SQLITE_NOTADB) rather than at open.
  const std::string journal = QueryText("PRAGMA journal_mode=WAL");
  if (journal != "wal") {
    throw StoreError("sqlite: PRAGMA journal_mode=WAL returned \"" + journal +
                     "\", not \"wal\", for " + name);
  }
  Exec("PRAGMA synchronous=FULL");
  if (const int64_t sync = QueryInt64("PRAGMA synchronous"); sync != 2) {
    throw StoreError("sqlite: PRAGMA synchronous reads back " + std::to_string(sync) +
                     " after synchronous=FULL, for " + name);
  }
  Exec("PRAGMA foreign_keys=ON");
  if (QueryInt64("PRAGMA foreign_keys") != 1) {
    throw StoreError("sqlite: PRAGMA foreign_keys=ON did not take effect, for " + name);
  }
}

void Database::Exec(std::string_view sql) {
  const std::string text(sql);
  char* error = nullptr;
  const int rc = sqlite3_exec(db_.get(), text.c_str(), nullptr, nullptr, &error);
  sqlite3_free(error);  // the same text is available from sqlite3_errmsg
  if (rc != SQLITE_OK) ThrowError(db_.get(), rc, sql);
}

int64_t Database::QueryInt64(std::string_view sql) {
  Statement statement(*this, sql);
  return statement.Step() ? statement.ColumnInt64(0) : 0;
}

std::string Database::QueryText(std::string_view sql) {
  Statement statement(*this, sql);
  return statement.Step() ? statement.ColumnText(0) : std::string();
}

int64_t Database::Changes() const { return sqlite3_changes64(db_.get()); }

Statement::Statement(const Database& db, std::string_view sql) : db_(db.handle()), sql_(sql) {
  const char* tail = nullptr;
  const int rc = sqlite3_prepare_v2(db_, sql_.data(), static_cast<int>(sql_.size()), &stmt_, &tail);
  if (rc != SQLITE_OK) ThrowError(db_, rc, sql_);
  if (stmt_ == nullptr) throw StoreError("sqlite: no SQL statement in: " + sql_);
  const std::string_view rest(tail, sql_.data() + sql_.size() - tail);
  if (!OnlyWhitespaceOrSemicolons(rest)) {
    sqlite3_finalize(stmt_);
    stmt_ = nullptr;
    throw StoreError("sqlite: more than one statement in: " + sql_);
  }
}

Statement::Statement(Statement&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)),
      stmt_(std::exchange(other.stmt_, nullptr)),
      sql_(std::move(other.sql_)) {}

Statement& Statement::operator=(Statement&& other) noexcept {
  if (this != &other) {
    sqlite3_finalize(stmt_);
    db_ = std::exchange(other.db_, nullptr);
    stmt_ = std::exchange(other.stmt_, nullptr);
    sql_ = std::move(other.sql_);
  }
  return *this;
}

Statement::~Statement() { sqlite3_finalize(stmt_); }

void Statement::Fail(int rc) const { ThrowError(db_, rc, sql_); }

void Statement::CheckBind(int rc) const {
  if (rc != SQLITE_OK) Fail(rc);
}

void Statement::Bind(int index, int64_t value) {
  CheckBind(sqlite3_bind_int64(stmt_, index, value));
}

void Statement::Bind(int index, double value) {
  CheckBind(sqlite3_bind_double(stmt_, index, value));
}

void Statement::Bind(int index, std::string_view text) {
  CheckBind(
      sqlite3_bind_text64(stmt_, index, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
}

void Statement::Bind(int index, Blob blob) {
  // A zero-length blob still binds as an empty BLOB, not NULL, because data() is never null
  // for a string_view made from a std::string; guard anyway.
  static constexpr char kEmpty = 0;
  const char* data = blob.bytes.data() != nullptr ? blob.bytes.data() : &kEmpty;
  // SQLITE_STATIC: no copy of what may be tens of MB; the bytes outlive the statement's step.
  CheckBind(sqlite3_bind_blob64(stmt_, index, data, blob.bytes.size(), SQLITE_STATIC));
}

void Statement::BindNull(int index) { CheckBind(sqlite3_bind_null(stmt_, index)); }

bool Statement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  Fail(rc);
}

void Statement::Execute() {
  while (Step()) {
  }
}

bool Statement::ColumnIsNull(int column) const {
  return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}

int64_t Statement::ColumnInt64(int column) const { return sqlite3_column_int64(stmt_, column); }

int Statement::ColumnInt(int column) const { return sqlite3_column_int(stmt_, column); }

double Statement::ColumnDouble(int column) const { return sqlite3_column_double(stmt_, column); }

std::string Statement::ColumnText(int column) const {
  const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, column));
  const int size = sqlite3_column_bytes(stmt_, column);  // after column_text, as documented
  return text != nullptr ? std::string(text, static_cast<size_t>(size)) : std::string();
}

std::string_view Statement::ColumnBlob(int column) const {
  const void* data = sqlite3_column_blob(stmt_, column);
  const int size = sqlite3_column_bytes(stmt_, column);
  return data != nullptr ? std::string_view(static_cast<const char*>(data), size)
                         : std::string_view();
}

void Statement::Reset() noexcept {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

Transaction::Transaction(Database& db) : db_(db) { db_.Exec("BEGIN IMMEDIATE"); }

Transaction::~Transaction() {
  if (done_) return;
  // Never throws: if COMMIT failed, or an error already rolled the transaction back, the
  // ROLLBACK error ("no transaction is active") is expected and harmless.
  sqlite3_exec(db_.handle(), "ROLLBACK", nullptr, nullptr, nullptr);
}

void Transaction::Commit() {
  db_.Exec("COMMIT");
  done_ = true;
}

}  // namespace granq::server::sqlite
