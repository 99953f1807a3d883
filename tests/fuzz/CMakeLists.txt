# libFuzzer targets, built with -DGPS_FUZZ=ON (clang; the whole build is then
# instrumented for coverage, AddressSanitizer and UBSan). scripts/fuzz.sh builds them in build-fuzz/
# and runs each over its corpus in tests/fuzz/corpus/<target>/.
find_package(cppzmq REQUIRED)
find_package(nlohmann_json REQUIRED)

function(gps_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} gps::warnings)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

gps_add_fuzzer(sweep_fuzz LIBS gps::config gps::server PkgConfig::YAMLCPP)
gps_add_fuzzer(envelope_fuzz LIBS gps::farm gps::proto)
gps_add_fuzzer(store_fuzz LIBS gps::store)
gps_add_fuzzer(coordinator_fuzz
  LIBS gps::server gps::farm gps::config gps::scheduler gps::store gps::base cppzmq
       spdlog::spdlog PkgConfig::YAMLCPP)
# The handlers are internal to gps::server: the target drives them through coordinator_impl.h.
target_include_directories(coordinator_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/coordinator/server/src)
gps_add_fuzzer(http_fuzz
  LIBS gps::dashboard gps::report gps::config gps::store gps::base nlohmann_json::nlohmann_json)
# The request handling is internal to gps::dashboard (site.h); the store comes from the tests' helper.
target_include_directories(http_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/coordinator/dashboard/src
                                             ${PROJECT_SOURCE_DIR}/tests/testing/include)
