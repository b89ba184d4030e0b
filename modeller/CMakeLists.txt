# vasculab::modeller — image I/O, the phantom, and (later) the modelling tools. Heavy libraries
# (ITK, VTK, GDCM, CGAL, TetGen) are PRIVATE and appear only in the .cpp bridges.
add_library(vasculab_modeller STATIC
  src/image.cpp
  src/mesh.cpp
  src/mesh_stats.cpp
  src/itk_image_io.cpp     # ITK: every image format but .vti and DICOM
  src/vtk_io.cpp           # VTK: .vti, surfaces, centrelines
  src/dicom.cpp            # GDCM + ITK's GDCMImageIO: DICOM files and series
  src/phantom.cpp
  src/cli_modeller.cpp     # `vasculab info|convert|phantom`
)
add_library(vasculab::modeller ALIAS vasculab_modeller)
target_include_directories(vasculab_modeller PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(vasculab_modeller
  PUBLIC vasculab::common Eigen3::Eigen
  PRIVATE vasculab_itk vasculab_gdcm ${VTK_LIBRARIES} CLI11::CLI11 nlohmann_json::nlohmann_json)
vasculab_warnings(vasculab_modeller)
vtk_module_autoinit(TARGETS vasculab_modeller MODULES ${VTK_LIBRARIES})
