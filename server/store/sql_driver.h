// The two drivers behind Connection and Statement (sql.h): SQLite (sqlite.cc) and PostgreSQL
// (postgres.cc). Internal to server/store; callers use sql.h.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "server/store/sql.h"

namespace safetune::store::detail {

class StatementDriver {
 public:
  virtual ~StatementDriver() = default;
  virtual void BindInt(int index, std::int64_t value) = 0;
  virtual void BindDouble(int index, double value) = 0;
  virtual void BindText(int index, std::string_view text) = 0;
  virtual void BindBlob(int index, const std::vector<unsigned char>& blob) = 0;
  virtual void BindNull(int index) = 0;
  virtual bool Step() = 0;
  virtual void Reset() = 0;
  virtual bool IsNull(int col) const = 0;
  virtual std::int64_t Int(int col) const = 0;
  virtual double Double(int col) const = 0;
  virtual std::string Text(int col) const = 0;
  virtual std::vector<unsigned char> Blob(int col) const = 0;
};

class ConnectionDriver {
 public:
  virtual ~ConnectionDriver() = default;
  virtual std::unique_ptr<StatementDriver> Prepare(std::string_view sql) = 0;
  virtual void Exec(const std::string& sql) = 0;
  virtual std::int64_t LastInsertRowId() const = 0;
  virtual int Changes() const = 0;
  virtual int UserVersion() = 0;
  virtual void SetUserVersion(int version) = 0;
  virtual bool InTransaction() const = 0;
  virtual bool IsBroken() const { return false; }
  virtual Dialect dialect() const = 0;
  virtual const std::string& path() const = 0;
  virtual sqlite3* raw() const { return nullptr; }
  // The statement that opens a transaction of `mode`.
  virtual const char* BeginSql(TxMode mode) const = 0;
};

std::unique_ptr<ConnectionDriver> OpenSqlite(const std::string& path,
                                             const ConnectionOptions& options);
// Throws StoreError (kCantOpen) when the PostgreSQL driver is not compiled in.
std::unique_ptr<ConnectionDriver> OpenPostgres(const std::string& url,
                                               const ConnectionOptions& options);

}  // namespace safetune::store::detail
