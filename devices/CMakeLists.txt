# every .cpp under src/: transports (hidapi, libusb, mock, replay), the protocol codec, the emulator
file(GLOB VASCULAB_DEVICES_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vasculab_devices STATIC ${VASCULAB_DEVICES_SOURCES})
add_library(vasculab::devices ALIAS vasculab_devices)
target_include_directories(vasculab_devices PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

# the USB stacks stay private: only hidapi_transport.cpp and libusb_transport.cpp include them
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(HIDAPI REQUIRED IMPORTED_TARGET hidapi-hidraw)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)

target_link_libraries(vasculab_devices PUBLIC vasculab::common Threads::Threads
  PRIVATE CLI11::CLI11 PkgConfig::HIDAPI PkgConfig::LIBUSB)
vasculab_warnings(vasculab_devices)
