# Farm tests: real coordinator / worker / client processes on loopback with ephemeral ports
# (LABEL farm), plus in-process unit tests of the framing and the stored configuration text.
find_package(cppzmq REQUIRED)
find_package(SQLite3 REQUIRED)

add_executable(farm_node farm_node_main.cc)
target_link_libraries(farm_node PRIVATE gps::server gps::farm_worker gps::client CLI11::CLI11
                                        gps::warnings)

gps_add_test(farm_wire_test SOURCES wire_test.cc
  LIBS gps::client gps::server gps::config gps::farm_worker)

gps_add_test(farm_process_test SOURCES farm_process_test.cc
  LIBS gps::client gps::proto cppzmq SQLite::SQLite3 LABEL farm)
target_compile_definitions(farm_process_test PRIVATE FARM_NODE="$<TARGET_FILE:farm_node>")
add_dependencies(farm_process_test farm_node)
