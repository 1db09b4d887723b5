# rac's optional native controller step, rac/_native/_core.cpp, built by pip through
# scikit-build-core (pyproject.toml, [tool.scikit-build]): `pip install -e ".[dev,native]"`.
#
# Pinocchio and Eigen come from the pin wheel's cmeel prefix (site-packages/cmeel.prefix) in the
# build environment, found through their CMake configs. The extension links to the wheel's
# compiled libpinocchio_default (its explicit instantiations of aba, crba, the regressor, the
# Jacobians, Model and Data), which keeps the compile near a minute instead of five; at run time
# it finds the installed pin's copy through an rpath relative to itself, and refuses to load
# under another Pinocchio version than the one it was compiled against.
#
# RAC_NATIVE (environment): unset: build it if a C++ compiler is found, else install rac without
# it (pure Python, one warning); 0: do not build it (pyproject.toml skips CMake); 1: a missing
# compiler or a failed build fails the install (CI).
cmake_minimum_required(VERSION 3.18...3.31)
project(rac LANGUAGES NONE)  # C++ only once a compiler is found: rac installs without one

set(RAC_NATIVE "$ENV{RAC_NATIVE}")

# Without the native step: one line saying why, then rac is the pure-Python package.
macro(rac_without_native why)
  if(RAC_NATIVE STREQUAL "1")
    message(FATAL_ERROR "rac: RAC_NATIVE=1 but the native controller step cannot be built: ${why}")
  endif()
  message(NOTICE "rac: the native controller step is not built (${why}); rac runs its pure-Python path")
  return()
endmacro()

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  rac_without_native("no C++ compiler found; set CXX or install g++ or clang++, then reinstall")
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)

# nanobind, as the build environment's Python imports it (scikit-build-core's prefix path also
# holds the target environment's site-packages, with another nanobind or none)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE _nb_dir OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
find_package(nanobind CONFIG REQUIRED PATHS "${_nb_dir}" NO_DEFAULT_PATH)

# The cmeel prefixes (site-packages/cmeel.prefix of pin, libpinocchio, cmeel-eigen, cmeel-boost...)
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
string(REPLACE ":" ";" _cmeel_prefix "${_cmeel_prefix}")
list(PREPEND CMAKE_PREFIX_PATH ${_cmeel_prefix})
find_package(Eigen3 3.4 CONFIG REQUIRED)
set(Boost_NO_WARN_NEW_VERSIONS ON)  # CMake's FindBoost predates the wheel's Boost; pinocchio's config uses it
find_package(pinocchio CONFIG REQUIRED)
message(STATUS "rac: Pinocchio ${pinocchio_VERSION} from ${pinocchio_DIR}")

# pinocchio::pinocchio_default's compiled instantiations (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
# declares them extern) without that target's PINOCCHIO_WITH_COLLISION, which would pull coal's
# headers into _core.cpp (+20 s of compile) for GeometryModel, which the step never uses; Model, Data
# and the algorithms do not depend on it.
add_library(rac_pinocchio INTERFACE)
target_link_libraries(rac_pinocchio INTERFACE pinocchio::pinocchio_headers
                                              "$<TARGET_LINKER_FILE:pinocchio::pinocchio_default>")
target_compile_definitions(rac_pinocchio INTERFACE PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION)

# NumPy's C API headers (the step reads its vectors through them)
execute_process(COMMAND "${Python_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
                OUTPUT_VARIABLE _numpy_include OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _numpy_rc)
if(NOT _numpy_rc EQUAL 0)
  message(FATAL_ERROR "rac: numpy is not importable by ${Python_EXECUTABLE}")
endif()

# NOMINSIZE: nanobind would otherwise compile the module with -Os; the step wants -O3
# (CMAKE_BUILD_TYPE Release). NB_SUPPRESS_WARNINGS: nanobind's headers as system headers.
nanobind_add_module(_core NB_STATIC NOMINSIZE NB_SUPPRESS_WARNINGS rac/_native/_core.cpp)
# the regressor call, compiled apart (see _regressor.cpp)
add_library(rac_regressor OBJECT rac/_native/_regressor.cpp)
set_target_properties(rac_regressor PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden
                                               VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(rac_regressor PRIVATE pinocchio::pinocchio_headers)  # header-only
target_link_libraries(_core PRIVATE rac_pinocchio rac_regressor)
# _core.cpp is the longest compile (~1 min): on a 2-core machine it has one core, and nanobind's own
# sources and _regressor.cpp take the other, one job at a time
set_property(GLOBAL APPEND PROPERTY JOB_POOLS rac_side=1)
set_property(TARGET nanobind-static rac_regressor PROPERTY JOB_POOL_COMPILE rac_side)
target_include_directories(_core SYSTEM PRIVATE "${_numpy_include}")

# The digest of the source the extension is built from, as rac._native.source_hash() computes it
# (sha256, first 16 hex digits): rac refuses an extension whose digest differs from its source's.
file(SHA256 "${CMAKE_CURRENT_SOURCE_DIR}/rac/_native/_core.cpp" _rac_sha)
string(SUBSTRING "${_rac_sha}" 0 16 RAC_SOURCE_HASH)
target_compile_definitions(_core PRIVATE RAC_SOURCE_HASH="${RAC_SOURCE_HASH}"
                                         RAC_PINOCCHIO_VERSION="${pinocchio_VERSION}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS rac/_native/_core.cpp)

# Warnings for our file (third-party headers are SYSTEM includes: imported targets, nanobind, numpy).
# -Wno-maybe-uninitialized: GCC's false positive on the output argument of Pinocchio's Jlog3
# (written through a const_cast in its header, inlined into task_refs).
foreach(_t _core rac_regressor)
  target_compile_options(${_t} PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang,AppleClang>:-Wall -Wextra>
                                       $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>
                                       -fno-strict-aliasing)  # as Python builds its extensions
  # GCC collects its garbage less often (below 1 GB): 15 % off _core.cpp's compile, at ~3 GB of memory
  target_compile_options(${_t} PRIVATE $<$<CXX_COMPILER_ID:GNU>:--param=ggc-min-expand=100
                                       --param=ggc-min-heapsize=1048576>)
endforeach()

# The installed pin's libraries: site-packages/rac/_native/_core*.so -> site-packages/cmeel.prefix/lib
if(APPLE)
  set_target_properties(_core PROPERTIES INSTALL_RPATH "@loader_path/../../cmeel.prefix/lib")
else()
  set_target_properties(_core PROPERTIES INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib")
endif()
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang" AND NOT APPLE)
  target_link_options(_core PRIVATE "LINKER:--as-needed")
endif()

install(TARGETS _core LIBRARY DESTINATION rac/_native)
