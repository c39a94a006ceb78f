# Repair the include directories that the ROS 2 PyPI wheels hard-code.
#
# The wheels' export_<pkg>__rosidl_generator_pyExport.cmake files name
# /opt/python/cp3XX-cp3XX/include/python3.X and .../site-packages/numpy/_core/include,
# the paths of the machine that built them. CMake refuses an imported target whose
# INTERFACE_INCLUDE_DIRECTORIES entry does not exist. At the end of configure this
# module replaces every such non-existent /opt/python/... entry with the Python and
# NumPy include directories of the interpreter found here. Where ROS comes from apt
# no entry matches and nothing changes. Needs CMake >= 3.19 (cmake_language(DEFER)).

function(og_repair_wheel_include_dirs)
  get_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(_py_inc "")
  set(_np_inc "")
  set(_found FALSE)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_new "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "^/opt/python/" AND NOT EXISTS "${_d}")
        if(NOT _found)
          find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
          set(_py_inc "${Python3_INCLUDE_DIRS}")
          set(_np_inc "${Python3_NumPy_INCLUDE_DIRS}")
          set(_found TRUE)
        endif()
        if(_d MATCHES "numpy")
          list(APPEND _new ${_np_inc})
        else()
          list(APPEND _new ${_py_inc})
        endif()
        set(_changed TRUE)
      else()
        list(APPEND _new "${_d}")
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _new)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
      message(STATUS "og_planner: repaired wheel include dirs of ${_t}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" CALL og_repair_wheel_include_dirs)
