# gps::store: the SQLite results store (docs/store-schema.md). SQLite stays private: the public header
# is a pimpl facade.
find_package(SQLite3 REQUIRED)
gps_add_library(store
  SOURCES src/results_store.cc
  PUBLIC_DEPS gps::base
  PRIVATE_DEPS SQLite::SQLite3)
