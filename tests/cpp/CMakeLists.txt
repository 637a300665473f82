find_package(GTest REQUIRED)
file(GLOB VMSERV_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(vmserv_tests ${VMSERV_TEST_SOURCES})
target_link_libraries(vmserv_tests PRIVATE vmserv::core GTest::gtest GTest::gtest_main)
# The gtest tests as two ctest shards (gtest's own sharding: every test runs in exactly one of
# them), not one ctest test a gtest test: the executable takes about 0.7 s to start, and the 80
# tests in a process each took 72 s under ctest -j2 (the shared 2-core machine, load 7.5) where
# the two shards took 4.2 s. A failure's output names the gtest test; one test alone:
# build/py/tests/cpp/vmserv_tests --gtest_filter=Suite.Name
set(VMSERV_TEST_SHARDS 2)
math(EXPR last_shard "${VMSERV_TEST_SHARDS} - 1")
foreach(shard RANGE ${last_shard})
  add_test(NAME vmserv_tests_shard_${shard} COMMAND vmserv_tests)
  set_tests_properties(vmserv_tests_shard_${shard} PROPERTIES ENVIRONMENT
    "GTEST_TOTAL_SHARDS=${VMSERV_TEST_SHARDS};GTEST_SHARD_INDEX=${shard}")
endforeach()
