cmake_minimum_required(VERSION 3.18...3.31)
project(vmserv VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(VMSERV_BUILD_TESTS "Build the C++ unit tests (ctest)" ON)
option(VMSERV_BUILD_PYTHON "Build the pybind11 module vmserv._core" ON)

# ViSP 3.5 (Debian 12) or 3.6 (Debian 13). Only the components the core links.
find_package(VISP REQUIRED COMPONENTS core vision klt robot vs visual_features)
find_package(OpenCV REQUIRED COMPONENTS core imgproc video calib3d)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_subdirectory(cpp)

if(VMSERV_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

if(VMSERV_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
