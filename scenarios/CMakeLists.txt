# every .cpp under src/: scenario files, sessions, journals, scoring, results
file(GLOB VASCULAB_SCENARIOS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vasculab_scenarios STATIC ${VASCULAB_SCENARIOS_SOURCES})
add_library(vasculab::scenarios ALIAS vasculab_scenarios)
target_include_directories(vasculab_scenarios PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# zlib: the journal's CRC-32, and `scenario pack` searching gzip files' content for patient data
target_link_libraries(vasculab_scenarios PUBLIC vasculab::simulator PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json ZLIB::ZLIB SQLite::SQLite3 glfw OpenGL::GL)
# the shipped instruments/ and recipes/ when no installed copy is found beside the program
target_compile_definitions(vasculab_scenarios PRIVATE VASCULAB_SCENARIOS_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
vasculab_warnings(vasculab_scenarios)
