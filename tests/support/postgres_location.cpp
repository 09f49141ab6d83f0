#include "postgres_location.h"

#include <cctype>
#include <cstdlib>
#include <functional>

#include "semmap/storage/sql.h"

namespace semmap::test_support {

std::string postgresTestUrl() {
  const char* url = std::getenv(kPostgresVariable);
  return url ? url : "";
}

std::string schemaName(const std::string& words) {
  std::string out = "t_";
  for (const char c : words) {
    out += std::isalnum(static_cast<unsigned char>(c)) ? static_cast<char>(std::tolower(static_cast<unsigned char>(c)))
                                                       : '_';
  }
  constexpr std::size_t kMaxName = 63, kKept = 46;
  if (out.size() > kMaxName)
    out = out.substr(0, kKept) + "_" + std::to_string(std::hash<std::string>{}(out) % 1'000'000'000'000'000);
  return out;
}

StatusOr<std::string> freshPostgresStore(const std::string& schema) {
  const std::string base = postgresTestUrl();
  if (base.empty()) return Status::FailedPrecondition(std::string(kPostgresVariable) + " is not set");
  SEMMAP_ASSIGN_OR_RETURN(storage::Database db, storage::Database::open(base));
  SEMMAP_RETURN_IF_ERROR(db.exec("DROP SCHEMA IF EXISTS " + schema + " CASCADE; CREATE SCHEMA " + schema));
  return base + (base.find('?') == std::string::npos ? "?" : "&") + "options=-csearch_path%3D" + schema +
         "&application_name=" + schema;
}

}  // namespace semmap::test_support
