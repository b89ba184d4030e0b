# every .cpp under src/: transports (hidapi, libusb, mock, replay), the protocol codec, the emulator
file(GLOB VASCULAB_DEVICES_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vasculab_devices STATIC ${VASCULAB_DEVICES_SOURCES})
add_library(vasculab::devices ALIAS vasculab_devices)
target_include_directories(vasculab_devices PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(vasculab_devices PUBLIC vasculab::common PRIVATE CLI11::CLI11)
vasculab_warnings(vasculab_devices)
