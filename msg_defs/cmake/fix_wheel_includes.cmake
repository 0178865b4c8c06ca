# Used only when building gpnet_msgs against ROS 2 Jazzy installed from PyPI wheels
# (pass -DCMAKE_PROJECT_INCLUDE=<this file>; a system ROS 2 install does not need it).
#
# The wheels' exported CMake targets carry include directories of the machine that built them
# (e.g. /opt/python/cp311-cp311/include/python3.11 and that machine's numpy include dir).
# At the end of configure, rewrite the INTERFACE_INCLUDE_DIRECTORIES of every imported target:
# a missing Python include dir becomes this interpreter's, a missing numpy include dir becomes
# this numpy's, and any other missing directory is dropped.

function(gpnet_fix_wheel_includes)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
  get_property(targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(target IN LISTS targets)
    get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT dirs)
      continue()
    endif()
    set(fixed "")
    set(changed FALSE)
    foreach(dir IN LISTS dirs)
      if(dir MATCHES "^\\$<" OR EXISTS "${dir}")
        list(APPEND fixed "${dir}")
      elseif(dir MATCHES "numpy")
        list(APPEND fixed ${Python3_NumPy_INCLUDE_DIRS})
        set(changed TRUE)
      elseif(dir MATCHES "include/python3")
        list(APPEND fixed ${Python3_INCLUDE_DIRS})
        set(changed TRUE)
      else()
        set(changed TRUE)
      endif()
    endforeach()
    if(changed)
      list(REMOVE_DUPLICATES fixed)
      set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${fixed}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL gpnet_fix_wheel_includes)
