add_library(vasculab_app STATIC cli_main.cpp)
target_include_directories(vasculab_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vasculab_app
  PUBLIC vasculab::modeller vasculab::simulator vasculab::haptics vasculab::devices vasculab::scenarios
  PRIVATE CLI11::CLI11)
vasculab_warnings(vasculab_app)

add_executable(vasculab main.cpp)
target_link_libraries(vasculab PRIVATE vasculab_app)
vasculab_warnings(vasculab)
