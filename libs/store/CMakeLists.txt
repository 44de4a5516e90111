# The SQLite rules every visforce store follows (WAL + synchronous=FULL,
# checkpoint after each commit, quick_check at open, online backup).
visforce_library(visforce_store
  SOURCES sqlite_db.cc
  HEADERS sqlite_db.h
  DEPS SQLite::SQLite3 absl::status absl::statusor absl::strings
       absl::str_format)

visforce_test(store_test
  SOURCES sqlite_db_test.cc
  DEPS visforce_store)
