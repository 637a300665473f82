# Python must be found before pybind11, or pybind11 may pick another interpreter.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 3.0 CONFIG REQUIRED)
file(GLOB VMSERV_BIND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_core MODULE ${VMSERV_BIND_SOURCES})
target_link_libraries(_core PRIVATE vmserv::core)
target_compile_definitions(_core PRIVATE VMSERV_VERSION="${PROJECT_VERSION}")
install(TARGETS _core DESTINATION vmserv)

# The type stub _core.pyi, generated from the freshly built module by pybind11-stubgen and
# installed beside it. The module is built into a stand-in package folder (build/.../stubgen/vmserv)
# so that it imports as vmserv._core without the Python sources.
option(VMSERV_BUILD_STUBS "Generate the type stub _core.pyi with pybind11-stubgen" ON)
if(VMSERV_BUILD_STUBS)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import pybind11_stubgen"
                  RESULT_VARIABLE VMSERV_STUBGEN_MISSING OUTPUT_QUIET ERROR_QUIET)
  if(VMSERV_STUBGEN_MISSING)
    message(FATAL_ERROR "pybind11-stubgen is missing from ${Python_EXECUTABLE}: install "
                        "scripts/requirements-build.txt, or configure with -DVMSERV_BUILD_STUBS=OFF")
  endif()
  set(VMSERV_STUB_ROOT ${CMAKE_CURRENT_BINARY_DIR}/stubgen)
  file(MAKE_DIRECTORY ${VMSERV_STUB_ROOT}/vmserv)
  file(WRITE ${VMSERV_STUB_ROOT}/vmserv/__init__.py "")
  set_target_properties(_core PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${VMSERV_STUB_ROOT}/vmserv)
  add_custom_command(
    TARGET _core POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${VMSERV_STUB_ROOT} ${Python_EXECUTABLE} -m pybind11_stubgen
            vmserv._core --output-dir ${VMSERV_STUB_ROOT}/out --exit-code
    COMMAND ${CMAKE_COMMAND} -E copy ${VMSERV_STUB_ROOT}/out/vmserv/_core.pyi ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi
    COMMENT "Generating the type stub vmserv/_core.pyi"
    VERBATIM)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi DESTINATION vmserv)
endif()
