cmake_minimum_required(VERSION 3.20)
# C is needed as well: VTK's config runs FindHDF5, which compiles C.
project(vasculab VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(VASCULAB_SANITIZE "address|thread|'' : build everything with a sanitizer" "")
if(VASCULAB_SANITIZE STREQUAL "address")
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(VASCULAB_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

include(cmake/Dependencies.cmake)

# our own code is warning-free; dependency headers come in as SYSTEM includes.
function(vasculab_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Werror)
endfunction()

add_subdirectory(common)
add_subdirectory(modeller)
add_subdirectory(devices)
add_subdirectory(haptics)
add_subdirectory(simulator)
add_subdirectory(scenarios)
add_subdirectory(app)

# our own switch: a dependency's config can leave BUILD_TESTING switched off in the cache.
option(VASCULAB_TESTS "build the GoogleTest suites under tests/" ON)
if(VASCULAB_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
option(VASCULAB_BENCH "build the benchmarks under bench/" ON)
if(VASCULAB_BENCH)
  add_subdirectory(bench)
endif()
