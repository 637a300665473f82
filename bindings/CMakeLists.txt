# Python must be found before pybind11, or pybind11 may pick another interpreter.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
file(GLOB VMSERV_BIND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_core MODULE ${VMSERV_BIND_SOURCES})
target_link_libraries(_core PRIVATE vmserv::core)
target_compile_definitions(_core PRIVATE VMSERV_VERSION="${PROJECT_VERSION}")
install(TARGETS _core DESTINATION vmserv)
