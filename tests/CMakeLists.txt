include(GoogleTest)

# real data: $VASCULAB_DATA at test time, else ../shared/data beside the checkout when present.
get_filename_component(VASCULAB_DEFAULT_DATA "${CMAKE_SOURCE_DIR}/../shared/data" ABSOLUTE)

add_library(vasculab_test_support STATIC support/test_support.cpp)
target_include_directories(vasculab_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(vasculab_test_support PUBLIC GTest::gtest vasculab::common)
target_compile_definitions(vasculab_test_support PRIVATE
  VASCULAB_DEFAULT_DATA="${VASCULAB_DEFAULT_DATA}"
  VASCULAB_BIN="$<TARGET_FILE:vasculab>"
  VASCULAB_SOURCE="${CMAKE_SOURCE_DIR}")
vasculab_warnings(vasculab_test_support)

function(vasculab_test_suite name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE vasculab_test_support GTest::gtest_main ${ARG_LIBS})
  vasculab_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endfunction()

vasculab_test_suite(common_tests SOURCES
  common/atomic_file_test.cpp
  common/progress_test.cpp
  common/hash_test.cpp
  LIBS vasculab::common)

# one foo_test.cpp per modeller/src/foo.cpp
file(GLOB VASCULAB_MODELLER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/modeller/*_test.cpp)
vasculab_test_suite(modeller_tests SOURCES ${VASCULAB_MODELLER_TESTS}
  LIBS vasculab::modeller vasculab_itk vasculab_gdcm)

# one foo_test.cpp per simulator/src/foo.cpp
file(GLOB VASCULAB_SIMULATOR_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/simulator/*_test.cpp)
if(VASCULAB_SIMULATOR_TESTS)
  # malloc_count.cpp interposes malloc: the real-time code's tests count allocations
  vasculab_test_suite(simulator_tests SOURCES ${VASCULAB_SIMULATOR_TESTS} support/malloc_count.cpp
    LIBS vasculab::simulator nlohmann_json::nlohmann_json)
endif()

# one foo_test.cpp per devices/src/foo.cpp and per haptics/src/foo.cpp
file(GLOB VASCULAB_DEVICES_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/devices/*_test.cpp)
if(VASCULAB_DEVICES_TESTS)
  vasculab_test_suite(devices_tests SOURCES ${VASCULAB_DEVICES_TESTS} support/malloc_count.cpp LIBS vasculab::devices)
  # the libusb and hidapi drivers against devices emulated through libumockdev's API
  if(UMOCKDEV_FOUND)
    target_link_libraries(devices_tests PRIVATE PkgConfig::UMOCKDEV)
    target_compile_definitions(devices_tests PRIVATE VASCULAB_HAVE_UMOCKDEV=1)
  endif()
endif()
file(GLOB VASCULAB_HAPTICS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/haptics/*_test.cpp)
if(VASCULAB_HAPTICS_TESTS)
  vasculab_test_suite(haptics_tests SOURCES ${VASCULAB_HAPTICS_TESTS} support/malloc_count.cpp
    LIBS vasculab::haptics nlohmann_json::nlohmann_json X11::X11 ${CMAKE_DL_LIBS})
endif()

# one foo_test.cpp per scenarios/src/foo.cpp
file(GLOB VASCULAB_SCENARIOS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scenarios/*_test.cpp)
if(VASCULAB_SCENARIOS_TESTS)
  vasculab_test_suite(scenarios_tests SOURCES ${VASCULAB_SCENARIOS_TESTS} support/malloc_count.cpp
    LIBS vasculab::scenarios nlohmann_json::nlohmann_json SQLite::SQLite3)
endif()

# the program as a user runs it: app/cli_test.cpp plus one app/cli_<group>_test.cpp per command group
file(GLOB VASCULAB_CLI_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/cli_*test.cpp)
vasculab_test_suite(app_tests SOURCES ${VASCULAB_CLI_TESTS}
  LIBS vasculab::modeller vasculab::scenarios nlohmann_json::nlohmann_json)
add_dependencies(app_tests vasculab)

# peak memory of reading a 512x512x600 DICOM series (writes ~315 MB of scratch files, ~1 min)
vasculab_test_suite(dicom_memory_tests SOURCES app/dicom_memory_test.cpp
  LIBS vasculab_itk nlohmann_json::nlohmann_json)
target_compile_definitions(dicom_memory_tests PRIVATE VASCULAB_BIN_PATH="$<TARGET_FILE:vasculab>")
add_dependencies(dicom_memory_tests vasculab)
# peak memory of a 512x512x600 mask to centreline in one piece (~160 MB of scratch, ~1 min)
vasculab_test_suite(centreline_memory_tests SOURCES app/centreline_memory_test.cpp LIBS vasculab::modeller)
target_compile_definitions(centreline_memory_tests PRIVATE VASCULAB_BIN_PATH="$<TARGET_FILE:vasculab>")
add_dependencies(centreline_memory_tests vasculab)
if(VASCULAB_SANITIZE)
  target_compile_definitions(dicom_memory_tests PRIVATE VASCULAB_SANITIZED=1)
  target_compile_definitions(centreline_memory_tests PRIVATE VASCULAB_SANITIZED=1)
endif()
