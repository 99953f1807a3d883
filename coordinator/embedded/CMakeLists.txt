# gps::embedded: `gpsfarm run`, the farm on one machine (a coordinator and N worker child processes
# of the gpsfarm binary over loopback) or with its workers as a Slurm job array (src/slurm.cc, the
# batch script scripts/slurm/gpsfarm-worker.sbatch compiled in by embed_script.cmake), with a
# progress line, a summary table and the report. Its command line is app/'s
# (app/src/run_command.cc).
set(worker_script ${PROJECT_SOURCE_DIR}/scripts/slurm/gpsfarm-worker.sbatch)
set(generated_script ${CMAKE_CURRENT_BINARY_DIR}/worker_script.cc)
add_custom_command(
  OUTPUT ${generated_script}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${generated_script} -DSCRIPT=${worker_script}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_script.cmake
  DEPENDS ${worker_script} ${CMAKE_CURRENT_SOURCE_DIR}/embed_script.cmake
          ${PROJECT_SOURCE_DIR}/cmake/embed_bytes.cmake
  COMMENT "Embedding the Slurm worker batch script into the binary")

gps_add_library(embedded
  SOURCES src/run.cc src/summary.cc src/slurm.cc ${generated_script}
  PUBLIC_DEPS gps::config gps::base
  PRIVATE_DEPS gps::client gps::store gps::report gps::report_input gps::dashboard gps::farm)
target_include_directories(gps_embedded PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
