# CMake build of the controller's C core and its FMI 2 / FMI 3 shared libraries, without
# Python (docs/architecture.md "Building the C code without Python").
#
# The same flags as fmu_controller/build.py (CFLAGS): -std=c99 -O3 -fPIC -ffp-contract=off
# -Wall -Wextra -Wpedantic -Werror -fvisibility=hidden (only the FMI functions are exported;
# no FMA contraction, so that every platform gives the same bits).
#
#   cmake -S <this dir> -B build -DFMI_HEADERS=<dir of fmi2Functions.h / fmi3Functions.h>
#         [-DGENERATED_DIR=<dir>] [-DROBOT_MODEL_C_DIR=<dir>] [-DFMI_VERSIONS="2;3"]
#         [-DCMAKE_TOOLCHAIN_FILE=<this dir>/cmake/toolchain-mingw64.cmake]
#   cmake --build build
#
# GENERATED_DIR (default: this directory, i.e. an FMU's sources/ folder) holds the files
# generated for one robot: robot_data.[ch], model_vars.[ch] and fmu_info.h (model
# identifier and GUID / instantiation token of the matching modelDescription.xml).
# fmu_info.h depends on the FMI version: for version V it is read from
# GENERATED_DIR/fmiV/fmu_info.h if that exists, else from GENERATED_DIR/fmu_info.h when its
# MODEL_IDENTIFIER ends in _fmiV (an FMU's sources/ folder has the one of its version).
# Versions without an fmu_info.h are skipped with a message; FMI_VERSIONS restricts them.
#
# ROBOT_MODEL_C_DIR (default: this directory, the flat layout of an FMU's sources/ folder)
# holds the robot's C rigid-body model mat3.[ch] and rbd.[ch]; in the repository it is
# robot_model/c (-DROBOT_MODEL_C_DIR=<repo>/robot_model/c).
#
# Targets: fmu_controller_core (static library: the law, the robot model, the instance
# logic; no FMI dependency) and one shared library per FMI version, named after the model
# identifier without a "lib" prefix (e.g. two_arm_humanoid_fmi2.so), ready for the FMU's
# binaries/<platform>/ folder.
cmake_minimum_required(VERSION 3.13)
project(fmu_controller C)

set(GENERATED_DIR "${CMAKE_CURRENT_SOURCE_DIR}" CACHE PATH
    "directory of the generated robot_data.[ch], model_vars.[ch] and fmu_info.h")
set(ROBOT_MODEL_C_DIR "${CMAKE_CURRENT_SOURCE_DIR}" CACHE PATH
    "directory of the robot's C rigid-body model mat3.[ch], rbd.[ch] (robot_model/c in the repository)")
set(FMI_HEADERS "" CACHE PATH "directory of the FMI 2 / FMI 3 headers (e.g. fmpy's c-code)")
set(FMI_VERSIONS "2;3" CACHE STRING "FMI versions to build (those with an fmu_info.h)")

# Keep in step with fmu_controller/build.py CORE_SOURCES and fmi_wrapper_sources()
# (tests/cmake_build_test.py checks it).
set(CORE_SOURCES linalg.c mat3.c rbd.c eig_extremes.c tree_ltl.c law_pinv.c law.c model.c)
# the ones of them in ROBOT_MODEL_C_DIR (robot_model/c), the others are in this directory
set(ROBOT_MODEL_SOURCES mat3.c rbd.c)
set(WRAPPER_SOURCES_COMMON fmu_common.c fmu_derivative.c)

foreach(f robot_data.c robot_data.h model_vars.c model_vars.h)
  if(NOT EXISTS "${GENERATED_DIR}/${f}")
    message(FATAL_ERROR "GENERATED_DIR=${GENERATED_DIR} has no ${f}: point it at an FMU's sources/ "
                        "folder or at the output of fmu_controller.build.generate_sources")
  endif()
endforeach()
foreach(f ${ROBOT_MODEL_SOURCES} mat3.h rbd.h)
  if(NOT EXISTS "${ROBOT_MODEL_C_DIR}/${f}")
    message(FATAL_ERROR "ROBOT_MODEL_C_DIR=${ROBOT_MODEL_C_DIR} has no ${f}: point it at an FMU's sources/ "
                        "folder or at robot_model/c of the repository")
  endif()
endforeach()

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_C_VISIBILITY_PRESET hidden)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

function(controller_flags target)
  # -O3 last, so that it wins over a build type's optimisation flags (robot_model/cbuild.py's CFLAGS)
  target_compile_options(${target} PRIVATE -ffp-contract=off -Wall -Wextra -Wpedantic -Werror -O3)
  if(WIN32)
    # PE has no ELF visibility: fmu_common.h's __attribute__((visibility("hidden"))) is
    # ignored with a warning there (exports are the FMI headers' dllexport); keep it a warning
    target_compile_options(${target} PRIVATE -Wno-error=attributes)
  endif()
  if(NOT WIN32)
    target_link_libraries(${target} PRIVATE m)
  endif()
  if(WIN32 AND CMAKE_C_COMPILER_ID STREQUAL "GNU")
    # no link time stamp in the PE header: identical sources give an identical DLL (and FMU)
    target_link_options(${target} PRIVATE -Wl,--no-insert-timestamp)
  endif()
endfunction()

set(core_files)
foreach(f ${CORE_SOURCES})
  if(f IN_LIST ROBOT_MODEL_SOURCES)
    list(APPEND core_files "${ROBOT_MODEL_C_DIR}/${f}")
  else()
    list(APPEND core_files "${CMAKE_CURRENT_SOURCE_DIR}/${f}")
  endif()
endforeach()
list(APPEND core_files "${GENERATED_DIR}/robot_data.c" "${GENERATED_DIR}/model_vars.c")

add_library(fmu_controller_core STATIC ${core_files})
target_include_directories(fmu_controller_core PUBLIC "${GENERATED_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}"
                           "${ROBOT_MODEL_C_DIR}")
controller_flags(fmu_controller_core)

foreach(v ${FMI_VERSIONS})
  if(NOT v MATCHES "^[23]$")
    message(FATAL_ERROR "FMI_VERSIONS: ${v} is not 2 or 3")
  endif()
  set(info "")
  if(EXISTS "${GENERATED_DIR}/fmi${v}/fmu_info.h")
    set(info_dir "${GENERATED_DIR}/fmi${v}")
  elseif(EXISTS "${GENERATED_DIR}/fmu_info.h")
    set(info_dir "${GENERATED_DIR}")
  else()
    set(info_dir "")
  endif()
  if(info_dir)
    file(STRINGS "${info_dir}/fmu_info.h" ident_line REGEX "#define MODEL_IDENTIFIER ")
    string(REGEX REPLACE ".*MODEL_IDENTIFIER \"([A-Za-z0-9_]+)\".*" "\\1" ident "${ident_line}")
  endif()
  if(NOT info_dir OR NOT ident MATCHES "_fmi${v}$")
    message(STATUS "FMI ${v}: no fmu_info.h for this version in ${GENERATED_DIR}: not built")
    continue()
  endif()
  if(NOT FMI_HEADERS OR NOT EXISTS "${FMI_HEADERS}/fmi${v}Functions.h")
    message(FATAL_ERROR "FMI_HEADERS=\"${FMI_HEADERS}\" has no fmi${v}Functions.h: give the directory "
                        "of the FMI ${v} headers (e.g. <site-packages>/fmpy/c-code)")
  endif()
  set(wrapper_files)
  foreach(f ${WRAPPER_SOURCES_COMMON} fmi${v}.c)
    list(APPEND wrapper_files "${CMAKE_CURRENT_SOURCE_DIR}/${f}")
  endforeach()
  add_library(fmi${v} SHARED ${wrapper_files})
  # fmu_info.h of this version first
  target_include_directories(fmi${v} PRIVATE "${info_dir}" "${FMI_HEADERS}")
  target_link_libraries(fmi${v} PRIVATE fmu_controller_core)
  controller_flags(fmi${v})
  set_target_properties(fmi${v} PROPERTIES OUTPUT_NAME "${ident}" PREFIX "")
  message(STATUS "FMI ${v}: ${ident}")
endforeach()
