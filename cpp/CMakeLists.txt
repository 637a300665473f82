file(GLOB_RECURSE VMSERV_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vmserv_core STATIC ${VMSERV_CORE_SOURCES})
add_library(vmserv::core ALIAS vmserv_core)
target_include_directories(vmserv_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# ViSP does not attach its include directories to its targets.
target_include_directories(vmserv_core SYSTEM PUBLIC ${VISP_INCLUDE_DIRS})
target_link_libraries(vmserv_core PUBLIC ${VISP_LIBRARIES} ${OpenCV_LIBS} Eigen3::Eigen)
target_compile_options(vmserv_core PRIVATE -Wall -Wextra)
