# gps::store: the SQLite results store (docs/store-schema.md): a writer only the coordinator opens
# (writer.h), a reader that opens read-only (reader.h), one schema module (src/schema.*) and the
# plain types both share (types.h). SQLite stays private: the public headers are pimpl facades.
find_package(SQLite3 REQUIRED)
gps_add_library(store
  SOURCES src/schema.cc src/reader.cc src/writer.cc
  PUBLIC_DEPS gps::base gps::proto gps::farm
  PRIVATE_DEPS SQLite::SQLite3)
