# The host nmpc-codegen of a cross build: codegen/ built on its own, with the
# build machine's compiler (the generator links GiNaC, which exists for the host
# only). The cross build adds this as an ExternalProject (CMakeLists.txt); it is
# not meant to be configured by hand.
cmake_minimum_required(VERSION 3.25)
project(nmpc_host_codegen LANGUAGES CXX)

if(CMAKE_CROSSCOMPILING)
  message(FATAL_ERROR "The host generator must not be cross-compiled (CMAKE_TOOLCHAIN_FILE=${CMAKE_TOOLCHAIN_FILE})")
endif()
if(NOT NMPC_SOURCE_DIR)
  message(FATAL_ERROR "NMPC_SOURCE_DIR (the project's root) is not set")
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
option(NMPC_WERROR "Treat warnings as errors (CI)" OFF)
add_compile_options(-Wall -Wextra -Wpedantic)
if(NMPC_WERROR)
  add_compile_options(-Werror)
endif()

add_subdirectory(${NMPC_SOURCE_DIR}/codegen codegen)
