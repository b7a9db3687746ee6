# c_candidate_gnc: a GNC node in C11 on rcl and the atlas_msgs C types.
#
# Built by `./atlas build-example c_candidate_gnc`, which passes the paths below from the
# project's environment. By hand:
#   cmake -S examples/c_candidate_gnc -B examples/c_candidate_gnc/build \
#     -DATLAS_VENV=$PWD/.venv -DATLAS_MSGS_PREFIX=$PWD/ros_ws/install/atlas_msgs \
#     -DATLAS_PYTHON_LIBDIR=<sysconfig LIBDIR> -DATLAS_WHEEL_LIBS="<site-packages/*.libs;...>"
#   cmake --build examples/c_candidate_gnc/build
# -DMISBEHAVE=extra builds the variant that publishes one message too many at step 40.
cmake_minimum_required(VERSION 3.16)
project(c_candidate_gnc C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

set(ATLAS_VENV "" CACHE PATH "the atlas virtual environment (.venv)")
set(ATLAS_MSGS_PREFIX "" CACHE PATH "the atlas_msgs install prefix (ros_ws/install/atlas_msgs)")
set(ATLAS_PYTHON_LIBDIR "" CACHE PATH "the directory of libpython3.11.so")
set(ATLAS_WHEEL_LIBS "" CACHE STRING "the ROS wheels' *.libs folders (their libraries' own dependencies)")
set(MISBEHAVE "" CACHE STRING "empty, or 'extra': publish one message beyond the due ones at step 40")

foreach(var ATLAS_VENV ATLAS_MSGS_PREFIX ATLAS_PYTHON_LIBDIR)
  if(NOT ${var})
    message(FATAL_ERROR "atlas-build: ${var} is not set (run ./atlas build-example c_candidate_gnc)")
  endif()
endforeach()

# Headers: the venv's ament-style include/<pkg>/<pkg>/... folders, and atlas_msgs'.
file(GLOB _pkg_includes LIST_DIRECTORIES true "${ATLAS_VENV}/include/*")
set(_includes "${ATLAS_MSGS_PREFIX}/include/atlas_msgs")
foreach(dir ${_pkg_includes})
  if(IS_DIRECTORY "${dir}")
    list(APPEND _includes "${dir}")
  endif()
endforeach()
foreach(header rcl/rcl.h rcutils/allocator.h rmw/rmw.h rosidl_runtime_c/type_hash.h
               atlas_msgs/msg/done.h std_msgs/msg/detail/header__struct.h)
  string(MAKE_C_IDENTIFIER "${header}" _id)
  find_path(_found_${_id} NAMES ${header} PATHS ${_includes} NO_DEFAULT_PATH)
  if(NOT _found_${_id})
    message(FATAL_ERROR "atlas-build: missing header ${header} (looked in ${ATLAS_VENV}/include/* and ${ATLAS_MSGS_PREFIX}/include)")
  endif()
endforeach()

# Libraries: rcl and its C dependencies from the venv, the atlas_msgs C type support, and
# libpython (the wheels' librcl links the Python type support of rcl_interfaces).
set(_libdirs "${ATLAS_VENV}/lib" "${ATLAS_MSGS_PREFIX}/lib")
set(_libs)
foreach(lib rcl rcutils rmw rosidl_runtime_c
            atlas_msgs__rosidl_typesupport_c atlas_msgs__rosidl_generator_c
            std_msgs__rosidl_generator_c builtin_interfaces__rosidl_generator_c)
  find_library(_lib_${lib} NAMES ${lib} PATHS ${_libdirs} NO_DEFAULT_PATH)
  if(NOT _lib_${lib})
    message(FATAL_ERROR "atlas-build: missing library lib${lib}.so (looked in ${_libdirs})")
  endif()
  list(APPEND _libs "${_lib_${lib}}")
endforeach()
find_library(_lib_python NAMES python3.11 PATHS "${ATLAS_PYTHON_LIBDIR}" NO_DEFAULT_PATH)
if(NOT _lib_python)
  message(FATAL_ERROR "atlas-build: missing library libpython3.11.so (looked in ${ATLAS_PYTHON_LIBDIR})")
endif()

add_executable(c_candidate_gnc main.c gnc_core.c vehicle_data.c json.c)
target_include_directories(c_candidate_gnc PRIVATE ${_includes})
target_compile_options(c_candidate_gnc PRIVATE -Wall -Wextra -Wno-unused-parameter)
if(MISBEHAVE STREQUAL "extra")
  target_compile_definitions(c_candidate_gnc PRIVATE MISBEHAVE_EXTRA=1)
elseif(NOT MISBEHAVE STREQUAL "")
  message(FATAL_ERROR "atlas-build: MISBEHAVE=${MISBEHAVE} is not a variant (empty or extra)")
endif()

set(_rpath ${_libdirs} ${ATLAS_WHEEL_LIBS} "${ATLAS_PYTHON_LIBDIR}")
set(_link_opts "LINKER:--no-as-needed" "LINKER:--disable-new-dtags")  # DT_RPATH: found by the dependencies too
foreach(dir ${ATLAS_WHEEL_LIBS})
  list(APPEND _link_opts "LINKER:-rpath-link,${dir}")
endforeach()
target_link_options(c_candidate_gnc PRIVATE ${_link_opts})
target_link_libraries(c_candidate_gnc PRIVATE ${_libs} "${_lib_python}" m)
set_target_properties(c_candidate_gnc PROPERTIES BUILD_RPATH "${_rpath}" INSTALL_RPATH "${_rpath}")
