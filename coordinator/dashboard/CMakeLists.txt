# gps::dashboard: the live web dashboard of a results store (docs/dashboard.md): the read-only
# model over gps::store and the report's aggregation and figures (src/model.cc), the HTTP server
# (src/dashboard.cc, libmicrohttpd), what it answers to a request (src/site.cc), the page's files
# compiled in (assets/ via embed_assets.cmake), and the work of the `dashboard` command (its command
# line is app/'s). Inside a coordinator (`gpsfarm coordinator --http`) it also shows the live
# workers and leases, which app/ hands it from the coordinator (gps/live/live_farm.h).
pkg_check_modules(MICROHTTPD REQUIRED IMPORTED_TARGET libmicrohttpd)
find_package(nlohmann_json REQUIRED)

set(dashboard_assets index.html dashboard.css dashboard.js favicon.svg)
set(asset_paths "")
foreach(asset IN LISTS dashboard_assets)
  list(APPEND asset_paths ${CMAKE_CURRENT_SOURCE_DIR}/assets/${asset})
endforeach()
set(generated_assets ${CMAKE_CURRENT_BINARY_DIR}/assets.cc)
# Commas, not semicolons: a list in a custom command's argument would split into arguments.
string(REPLACE ";" "," asset_names "${dashboard_assets}")
add_custom_command(
  OUTPUT ${generated_assets}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${generated_assets}
          -DASSET_DIR=${CMAKE_CURRENT_SOURCE_DIR}/assets -DASSETS=${asset_names}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS ${asset_paths} ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
          ${PROJECT_SOURCE_DIR}/cmake/embed_bytes.cmake
  COMMENT "Embedding the dashboard's page into the binary")

gps_add_library(dashboard
  SOURCES src/dashboard.cc src/site.cc src/model.cc src/dashboard_command.cc ${generated_assets}
  PUBLIC_DEPS gps::base gps::live
  PRIVATE_DEPS gps::store gps::report gps::report_input gps::farm gps::config PkgConfig::MICROHTTPD nlohmann_json::nlohmann_json
               spdlog::spdlog)
target_include_directories(gps_dashboard PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
