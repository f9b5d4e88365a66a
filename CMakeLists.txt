cmake_minimum_required(VERSION 3.18...3.31)
project(PinvIK VERSION 0.1.0 LANGUAGES CXX)

option(PINVIK_PYTHON   "Build the pinvik_core Python module (pybind11)" ON)
option(PINVIK_TESTS    "Build the GoogleTest suite pinvik_tests"         OFF)
option(PINVIK_BENCH    "Build the benchmarks (need orocos KDL)"          OFF)
option(PINVIK_SANITIZE "Build with AddressSanitizer + UBSan"             OFF)
option(PINVIK_FUZZ     "Build the libFuzzer target (clang; implies the sanitizers)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

add_compile_options(-Wall -Wextra)
if(PINVIK_FUZZ)
  # Coverage for libFuzzer in everything; the fuzzer's main only in the fuzz target (below).
  add_compile_options(-fsanitize=fuzzer-no-link)
  set(PINVIK_SANITIZE ON)
endif()
if(PINVIK_SANITIZE)
  set(_san -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_compile_options(${_san})
  add_link_options(${_san})
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)  # SequenceSolver's lanes (Options::threads)

# --- core library (pure C++17 + Eigen, no Python) ---------------------------
file(GLOB PINVIK_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/native/src/*.cpp)
add_library(pinvik STATIC ${PINVIK_SOURCES})
target_include_directories(pinvik PUBLIC ${PROJECT_SOURCE_DIR}/native/include)
target_link_libraries(pinvik PUBLIC Eigen3::Eigen Threads::Threads)
set_target_properties(pinvik PROPERTIES POSITION_INDEPENDENT_CODE ON)

# --- Python module ------------------------------------------------------------
if(PINVIK_PYTHON)
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB PINVIK_PY_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/native/python/*.cpp)
  pybind11_add_module(pinvik_core ${PINVIK_PY_SOURCES})
  target_link_libraries(pinvik_core PRIVATE pinvik)
  # scikit-build-core installs "." into the wheel's platlib root.
  install(TARGETS pinvik_core DESTINATION .)
  install(FILES native/python/pinvik_core.pyi DESTINATION .)
endif()

# --- GoogleTest suite ---------------------------------------------------------
if(PINVIK_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  include(GoogleTest)
  file(GLOB PINVIK_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/native/*.cpp)
  add_executable(pinvik_tests ${PINVIK_TEST_SOURCES})
  target_link_libraries(pinvik_tests PRIVATE pinvik GTest::gtest_main)
  gtest_discover_tests(pinvik_tests DISCOVERY_MODE PRE_TEST)
endif()

# --- benchmarks (compared against orocos KDL) ---------------------------------
if(PINVIK_BENCH)
  find_package(orocos_kdl REQUIRED)   # exports orocos_kdl_LIBRARIES / _INCLUDE_DIRS
  file(GLOB PINVIK_BENCH_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/native/bench/*.cpp)
  foreach(src ${PINVIK_BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(pinvik_bench_${name} ${src})
    target_include_directories(pinvik_bench_${name} PRIVATE ${orocos_kdl_INCLUDE_DIRS})
    target_link_libraries(pinvik_bench_${name} PRIVATE pinvik ${orocos_kdl_LIBRARIES})
    # Executables land in <build>/bin/<file stem>; `make bench` runs them all.
    set_target_properties(pinvik_bench_${name} PROPERTIES
      OUTPUT_NAME ${name} RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  endforeach()
endif()

# --- libFuzzer target (make fuzz) ----------------------------------------------
if(PINVIK_FUZZ)
  add_executable(pinvik_fuzz ${PROJECT_SOURCE_DIR}/native/fuzz/fuzz_solve.cpp)
  target_link_libraries(pinvik_fuzz PRIVATE pinvik)
  target_link_options(pinvik_fuzz PRIVATE -fsanitize=fuzzer)
endif()
