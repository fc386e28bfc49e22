# Injected with -DCMAKE_PROJECT_INCLUDE=... by `make build`.
#
# The ROS 2 Jazzy wheels on PyPI export CMake targets whose
# INTERFACE_INCLUDE_DIRECTORIES name the wheel builder's Python
# (/opt/python/cp311-cp311/...). CMake refuses to generate with a missing
# include directory, so at the end of configuration drop every such directory
# from the imported targets. Installed files stay untouched; this machine's own
# Python and numpy include directories are found by FindPython3 as usual.
cmake_minimum_required(VERSION 3.21)

function(_ipcs_drop_missing_include_dirs)
  get_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_dropped FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        set(_dropped TRUE)
      endif()
    endforeach()
    if(_dropped)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL _ipcs_drop_missing_include_dirs)
