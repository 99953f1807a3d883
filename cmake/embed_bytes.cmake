# Helpers for the build's `cmake -P` scripts that compile files into the binary
# (coordinator/dashboard/embed_assets.cmake, coordinator/embedded/embed_script.cmake).

# Sets `out_var` to the bytes of `path` as a C initialiser list ("0x23,0x21,..."), 24 bytes per
# line so the generated file stays readable in an editor; an empty file is an error.
function(gps_bytes_as_c_array path out_var)
  file(READ "${path}" hex HEX)
  string(LENGTH "${hex}" digits)
  if(digits EQUAL 0)
    message(FATAL_ERROR "embedding ${path}: the file is empty")
  endif()
  string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," bytes "${hex}")
  string(REGEX REPLACE "((0x[0-9a-f][0-9a-f],){24})" "\\1\n    " bytes "${bytes}")
  set(${out_var} "${bytes}" PARENT_SCOPE)
endfunction()

# Writes `content` to `output`, replacing the file only when it differs, so an unchanged input
# does not recompile what includes it.
function(gps_write_if_different output content)
  file(WRITE "${output}.tmp" "${content}")
  file(COPY_FILE "${output}.tmp" "${output}" ONLY_IF_DIFFERENT)
  file(REMOVE "${output}.tmp")
endfunction()
