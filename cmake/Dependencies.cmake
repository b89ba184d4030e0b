# every third-party package the project uses, found once. `make deps` installs them on Debian 12.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(ITK 5.2 REQUIRED COMPONENTS
  ITKCommon ITKIOImageBase ITKIOGDCM ITKIOMeta ITKIONRRD ITKIONIFTI ITKIOGIPL ITKIOVTK
  ITKSmoothing ITKImageGradient ITKAnisotropicSmoothing ITKImageFeature ITKImageFilterBase ITKImageFunction
  ITKImageGrid ITKImageIntensity ITKTransform ITKThresholding ITKFastMarching ITKConnectedComponents
  ITKDistanceMap ITKMathematicalMorphology ITKBinaryMathematicalMorphology)
find_package(VTK 9.1 REQUIRED COMPONENTS
  CommonCore CommonDataModel IOXML IOLegacy IOGeometry IOPLY IOImport IOExport IOImage FiltersCore
  FiltersGeneral FiltersModeling FiltersSources FiltersGeometry FiltersExtraction FiltersVerdict
  ImagingStencil ImagingCore RenderingCore RenderingOpenGL2 RenderingAnnotation RenderingFreeType
  InteractionStyle)
find_package(CGAL 5.5 REQUIRED)
find_package(GDCM REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(glfw3 3.3 REQUIRED)
find_package(X11 REQUIRED)  # the keyboard-device tests type keys through Xlib and XTest
find_package(OpenGL REQUIRED)  # the session's window (a textured quad)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(ZLIB REQUIRED)     # crc32 of the session journal
find_package(SQLite3 REQUIRED)  # the results database
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
# optional, tests only: libumockdev's C API (hot-unplug and usbdevfs emulation); the tests that
# need it skip, saying so, when it is absent
pkg_check_modules(UMOCKDEV QUIET IMPORTED_TARGET umockdev-1.0)

# TetGen 1.5 ships no CMake or pkg-config file on Debian: find it by hand.
find_path(TETGEN_INCLUDE_DIR tetgen.h REQUIRED)
find_library(TETGEN_LIBRARY NAMES tet REQUIRED)
if(NOT TARGET vasculab_tetgen)
  add_library(vasculab_tetgen INTERFACE)
  target_include_directories(vasculab_tetgen SYSTEM INTERFACE ${TETGEN_INCLUDE_DIR})
  target_link_libraries(vasculab_tetgen INTERFACE ${TETGEN_LIBRARY})
  # tetgen.h must see TETLIBRARY to declare the library API.
  target_compile_definitions(vasculab_tetgen INTERFACE TETLIBRARY)
endif()

# ITK's use-file adds include directories globally; keep ITK behind one interface target instead.
if(NOT TARGET vasculab_itk)
  add_library(vasculab_itk INTERFACE)
  target_include_directories(vasculab_itk SYSTEM INTERFACE ${ITK_INCLUDE_DIRS})
  target_link_libraries(vasculab_itk INTERFACE ${ITK_LIBRARIES})
endif()

# GDCM (DICOM scanning and tags), used by dicom.cpp and the DICOM tests.
if(NOT TARGET vasculab_gdcm)
  add_library(vasculab_gdcm INTERFACE)
  target_include_directories(vasculab_gdcm SYSTEM INTERFACE ${GDCM_INCLUDE_DIRS})
  target_link_libraries(vasculab_gdcm INTERFACE gdcmMSFF gdcmDSED)
endif()
