cmake_minimum_required(VERSION 3.20)
project(stalkdem VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

option(STALK_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
if(STALK_SANITIZE)
  # float-cast-overflow (a double out of range or NaN converted to an integer: UB) is not part of
  # -fsanitize=undefined in GCC. Every finding is fatal (-fno-sanitize-recover=all): a test that
  # triggers one fails. The test environment is set in tests/CMakeLists.txt.
  add_compile_options(-fsanitize=address,undefined,float-cast-overflow -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined,float-cast-overflow)
endif()
add_compile_options(-Wall -Wextra -Wpedantic)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(GSL REQUIRED)
find_package(NLopt REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS CXX)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenMP REQUIRED)
find_package(Catch2 2 REQUIRED)

add_subdirectory(core)
add_subdirectory(calib)
add_subdirectory(uq)
add_subdirectory(apps)
add_subdirectory(bench)

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
