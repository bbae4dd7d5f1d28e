cmake_minimum_required(VERSION 3.18)
project(qbilateral LANGUAGES C)

# The C99 core: a shared library loaded by the Python package through ctypes (so the
# extension needs no Python or numpy headers, and long runs release the GIL).
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

file(GLOB QB_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/csrc/src/*.c)
add_library(qbcore SHARED ${QB_CORE_SOURCES})
target_include_directories(qbcore PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/csrc/include)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  # -fno-semantic-interposition: calls between the core's own exported functions bind
  # inside the library (no PLT), so that link-time optimization may inline them (the
  # sampled part's small blocks: observers, actuator, controller).  -O3: its vectorized
  # element-wise loops (the column-major matrix-vector products) are bit for bit -O2's
  # (no reassociation; ISO C99 mode keeps contraction into FMA off), 5 % faster on the
  # paper's runs (interleaved A/B, 2026-12-16)
  target_compile_options(qbcore PRIVATE -Wall -Wextra -pedantic -O3 -fno-semantic-interposition)
endif()
include(CheckIPOSupported)
check_ipo_supported(RESULT QB_IPO_OK OUTPUT QB_IPO_MSG LANGUAGES C)
if(QB_IPO_OK)
  set_property(TARGET qbcore PROPERTY INTERPROCEDURAL_OPTIMIZATION TRUE)
endif()
find_library(MATH_LIBRARY m)
if(MATH_LIBRARY)
  target_link_libraries(qbcore PRIVATE ${MATH_LIBRARY})
endif()

# The real-time runner (csrc/rt/, outside the library's glob): linked against libqbcore,
# found next to it at run time through the rpath ($ORIGIN/.. once installed in
# qbilateral/_native/bin; the build tree's own path before that).  POSIX only.
if(UNIX)
  file(GLOB QB_RT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/csrc/rt/*.c)
  add_executable(qbilateral-rt ${QB_RT_SOURCES})
  target_include_directories(qbilateral-rt PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/csrc/rt)
  target_link_libraries(qbilateral-rt PRIVATE qbcore ${CMAKE_DL_LIBS})
  if(MATH_LIBRARY)
    target_link_libraries(qbilateral-rt PRIVATE ${MATH_LIBRARY})
  endif()
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(qbilateral-rt PRIVATE -Wall -Wextra -pedantic -O2)
  endif()
  set_target_properties(qbilateral-rt PROPERTIES INSTALL_RPATH "$ORIGIN/..")
endif()

if(SKBUILD)
  if(TARGET qbilateral-rt)
    install(TARGETS qbilateral-rt RUNTIME DESTINATION qbilateral/_native/bin)
  endif()
  install(TARGETS qbcore LIBRARY DESTINATION qbilateral/_native RUNTIME DESTINATION qbilateral/_native)
  # The C sources travel with the package so that code export can ship them.
  install(DIRECTORY csrc/include/ DESTINATION qbilateral/_native/include)
  install(DIRECTORY csrc/src/ DESTINATION qbilateral/_native/src)
  # The paper's scenario files, for `qbilateral reproduce` outside a checkout.
  install(DIRECTORY scenarios/ DESTINATION qbilateral/experiments/scenarios FILES_MATCHING PATTERN "*.toml")
endif()
