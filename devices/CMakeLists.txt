# every .cpp under src/: transports (hidapi, libusb, mock, replay), the protocol codec, the emulator
file(GLOB VASCULAB_DEVICES_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vasculab_devices STATIC ${VASCULAB_DEVICES_SOURCES})
add_library(vasculab::devices ALIAS vasculab_devices)
target_include_directories(vasculab_devices PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

# the USB stacks stay private: only hidapi_transport.cpp and libusb_transport.cpp include them.
# hidapi's hidraw backend (not hidapi-libusb): the kernel's HID driver keeps the device.
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(VASCULAB_HIDRAW REQUIRED IMPORTED_TARGET hidapi-hidraw)
if(NOT TARGET PkgConfig::LIBUSB)
  pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
endif()

target_link_libraries(vasculab_devices PUBLIC vasculab::common Threads::Threads
  PRIVATE CLI11::CLI11 PkgConfig::VASCULAB_HIDRAW PkgConfig::LIBUSB)
vasculab_warnings(vasculab_devices)
