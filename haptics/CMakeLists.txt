# every .cpp under src/: the device abstraction, the safety chain, the 1 kHz loop, the registry
file(GLOB VASCULAB_HAPTICS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vasculab_haptics STATIC ${VASCULAB_HAPTICS_SOURCES})
add_library(vasculab::haptics ALIAS vasculab_haptics)
target_include_directories(vasculab_haptics PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(vasculab_haptics PUBLIC vasculab::devices PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json glfw)
vasculab_warnings(vasculab_haptics)
