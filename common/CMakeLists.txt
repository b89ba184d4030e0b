add_library(vasculab_common STATIC src/error.cpp src/progress.cpp src/atomic_file.cpp src/hash.cpp src/private_display.cpp)
add_library(vasculab::common ALIAS vasculab_common)
target_include_directories(vasculab_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
vasculab_warnings(vasculab_common)
