// Store locations in the test PostgreSQL database: SEMMAP_TEST_POSTGRES is
// its URL (tests/run starts a throwaway cluster, tests/support/pg_cluster.sh,
// and sets it); each location is a fresh schema of it.
#pragma once

#include <string>

#include "semmap/core/status.h"

namespace semmap::test_support {

inline constexpr const char* kPostgresVariable = "SEMMAP_TEST_POSTGRES";

// The URL of the test database; empty when the variable is unset.
std::string postgresTestUrl();

// A name PostgreSQL takes unquoted, from `words`: lower case letters, digits
// and _, at most 63 characters (a hash keeps long ones apart).
std::string schemaName(const std::string& words);

// The schema `schema` of the test database made anew (dropped with all in it
// first), and the URL of the store there: its search_path is the schema, its
// application_name too (to find its sessions in pg_stat_activity).
StatusOr<std::string> freshPostgresStore(const std::string& schema);

}  // namespace semmap::test_support
