# The PyPI ROS wheels were built in a manylinux container and their exported CMake targets name
# that container's Python/NumPy include folders (e.g. /opt/python/cp311-cp311/include/python3.11),
# which CMake's generate step refuses. Drop, from every imported target's
# INTERFACE_INCLUDE_DIRECTORIES, the plain paths that do not exist (generator expressions kept).
# Harmless on an apt install, where every path exists. Call it before ament_package().
function(drop_missing_include_dirs)
  get_directory_property(targets IMPORTED_TARGETS)
  foreach(target IN LISTS targets)
    get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT dirs)
      continue()
    endif()
    set(kept "")
    foreach(dir IN LISTS dirs)
      if(dir MATCHES "^\\$<" OR EXISTS "${dir}")
        list(APPEND kept "${dir}")
      endif()
    endforeach()
    set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
  endforeach()
endfunction()
