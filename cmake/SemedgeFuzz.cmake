# SEMEDGE_FUZZ=ON: the sanitized clang configuration of the libFuzzer targets (tools/fuzz,
# run by scripts/fuzz.sh). Every target, so also the proto, geo and submap libraries under
# test, is compiled with ASan and UBSan (a UB report aborts) and with libFuzzer's coverage
# instrumentation (-fsanitize=fuzzer-no-link; without it the fuzzer sees only its own file and
# mutates blind). Only the fuzzer executables link libFuzzer itself. Off by default: the
# normal g++ build is unchanged.
option(SEMEDGE_FUZZ "Build the libFuzzer targets with ASan and UBSan (needs clang)" OFF)

if(SEMEDGE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SEMEDGE_FUZZ=ON needs clang for libFuzzer: configure with "
                        "-DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 (scripts/fuzz.sh does)")
  endif()
  set(SEMEDGE_SANITIZER_FLAGS
    -fsanitize=address,undefined
    -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer
  )
  add_compile_options(${SEMEDGE_SANITIZER_FLAGS} -fsanitize=fuzzer-no-link)
  add_link_options(${SEMEDGE_SANITIZER_FLAGS})
endif()
