cmake_minimum_required(VERSION 3.18)
# C is needed: PCL's VTK config asks for MPI::MPI_C.
project(scenecut3d_native LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Debian's PCL is built without AVX; code generated for the host CPU or for AVX mismatches Eigen's
# alignment and segfaults. Refuse such flags coming from the environment.
foreach(flags_var CMAKE_CXX_FLAGS CMAKE_CXX_FLAGS_RELEASE CMAKE_CXX_FLAGS_RELWITHDEBINFO)
  if("${${flags_var}}" MATCHES "-march=(native|x86-64-v[34])|-m(avx|fma)")
    message(FATAL_ERROR "${flags_var}='${${flags_var}}': AVX code generation breaks Eigen alignment with Debian's PCL")
  endif()
endforeach()

# (PCL 1.13's CMake config prints policy warnings CMP0144/CMP0167 with CMake >= 3.27: harmless.)
find_package(Python REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
# common: point clouds; features: normals, edges; segmentation: planes, connected components,
# supervoxels and LCCP; io: PCD files.
find_package(PCL 1.10 REQUIRED COMPONENTS common features segmentation io)

# The segmentation core. It links PCL's common library alone: the PCL classes it uses (integral-image
# normals, multi-plane segmentation) are built from PCL's headers (PCL_NO_PRECOMPILE), so that
# segmenting loads neither PCL's feature and segmentation libraries and the filter, search and
# sample-consensus libraries they link (35 MB resident, relocated at import) nor PCL's I/O and VTK.
pybind11_add_module(_native
    native/bindings.cpp
    native/clouds.cpp
    native/normals.cpp
    native/planes.cpp
    native/moments.cpp
    native/depth.cpp
    native/contours.cpp
    native/owt.cpp
    native/tsdf.cpp)
target_include_directories(_native PRIVATE ${PCL_INCLUDE_DIRS} native)
# higra's C++ headers (and the xtensor it bundles), shipped in its wheel: owt.cpp calls its
# mean_pb_hierarchy with the GIL released.
execute_process(COMMAND "${Python_EXECUTABLE}" -c "import higra; print(higra.get_include(), higra.get_lib_include(), sep=';')"
                OUTPUT_VARIABLE HIGRA_INCLUDE_DIRS OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE higra_found)
if(NOT higra_found EQUAL 0)
  message(FATAL_ERROR "higra (pip install higra) is needed at build time for its C++ headers")
endif()
set_source_files_properties(native/owt.cpp PROPERTIES INCLUDE_DIRECTORIES "${HIGRA_INCLUDE_DIRS}"
                            COMPILE_OPTIONS "-Wno-unused-local-typedefs")
target_compile_definitions(_native PRIVATE ${PCL_DEFINITIONS} PCL_NO_PRECOMPILE)
target_compile_options(_native PRIVATE -Wall -Wextra -Wno-unused-parameter)
# FLANN's headers, which PCL's k-d tree brings, compress a saved index with LZ4 (libflann-dev
# depends on liblz4-dev).
find_library(LZ4_LIBRARY lz4 REQUIRED)
target_link_libraries(_native PRIVATE ${PCL_COMMON_LIBRARIES} ${LZ4_LIBRARY} Threads::Threads)

# PCL's own methods, the peers' (edges, Trevor et al. connected components, LCCP), as Debian's PCL
# libraries run them; loaded only by what calls them.
pybind11_add_module(_pcl_methods
    native/pcl_methods_bindings.cpp
    native/clouds.cpp
    native/edges.cpp
    native/planes.cpp
    native/organized_segmentation.cpp
    native/lccp.cpp)
target_include_directories(_pcl_methods PRIVATE ${PCL_INCLUDE_DIRS} native)
target_compile_definitions(_pcl_methods PRIVATE ${PCL_DEFINITIONS})
target_compile_options(_pcl_methods PRIVATE -Wall -Wextra -Wno-unused-parameter)
target_link_libraries(_pcl_methods PRIVATE ${PCL_COMMON_LIBRARIES} ${PCL_FEATURES_LIBRARIES} ${PCL_SEGMENTATION_LIBRARIES})

# PCD files (PCL's PCDReader and PCDWriter), loaded only by what reads or writes them.
pybind11_add_module(_pcd native/pcd_bindings.cpp native/pcd_io.cpp)
target_include_directories(_pcd PRIVATE ${PCL_INCLUDE_DIRS} native)
target_compile_definitions(_pcd PRIVATE ${PCL_DEFINITIONS})
target_compile_options(_pcd PRIVATE -Wall -Wextra -Wno-unused-parameter)
target_link_libraries(_pcd PRIVATE ${PCL_COMMON_LIBRARIES} ${PCL_IO_LIBRARIES})

install(TARGETS _native _pcl_methods _pcd LIBRARY DESTINATION scenecut3d)
