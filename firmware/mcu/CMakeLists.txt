# The L-NMPC on a bare-metal Cortex-M7 (issue 12): images for QEMU's
# mps2-an500 and a link-only STM32H743 build, cross-compiled by the cortex-m7
# preset (cmake/toolchains/arm-none-eabi-cortex-m7.cmake); in a host build only
# the host's reference for their replay test, l-nmpc-replay.
if(NOT CMAKE_SYSTEM_NAME STREQUAL "Generic")
  add_executable(l-nmpc-replay host_replay.cpp)
  target_link_libraries(l-nmpc-replay PRIVATE l_nmpc_model l_nmpc_float_model nmpc_engine)
  return()
endif()

# What the cross build takes from the host build (build/, preset default):
# the simulator that records the L-NMPC's inputs and the reference replay.
set(NMPC_HOST_SIM "" CACHE FILEPATH "host tricopter-sim (records the L-NMPC's inputs)")
set(NMPC_HOST_L_NMPC_REPLAY "" CACHE FILEPATH "host l-nmpc-replay (the replay test's reference)")
foreach(tool NMPC_HOST_SIM NMPC_HOST_L_NMPC_REPLAY)
  if(NOT EXISTS "${${tool}}")
    message(FATAL_ERROR "${tool} '${${tool}}' does not exist: build the host first "
                        "(cmake --preset default && cmake --build build --target tricopter-sim l-nmpc-replay nmpc-codegen)")
  endif()
endforeach()
find_program(NMPC_QEMU_SYSTEM_ARM qemu-system-arm REQUIRED)
find_program(NMPC_PYTHON3 python3 REQUIRED)
set(targets ${PROJECT_SOURCE_DIR}/firmware/targets)

# The recording: config/square.yaml flown by the host's loop; the replay
# covers samples 700-1299 (take-off long done, the set-point step of the
# first way-point at 10 s = sample 1000 in the middle).
set(NMPC_REPLAY_FIRST 700 CACHE STRING "first recorded sample in the images")
set(NMPC_REPLAY_SAMPLES 600 CACHE STRING "recorded samples in the images")
set(record ${CMAKE_CURRENT_BINARY_DIR}/record)
set(inputs ${record}/l_nmpc_inputs.csv)
add_custom_command(OUTPUT ${inputs}
  COMMAND ${NMPC_HOST_SIM} --scenario ${PROJECT_SOURCE_DIR}/config/square.yaml --out ${record}/square
          --no-plots --quiet --record-l-nmpc ${inputs}
  DEPENDS ${NMPC_HOST_SIM} ${PROJECT_SOURCE_DIR}/config/square.yaml ${PROJECT_SOURCE_DIR}/config/tricopter.yaml
  COMMENT "tricopter-sim config/square.yaml: recording the L-NMPC's inputs"
  VERBATIM)

# The FPU of each scalar's images: double on the double-precision FPU
# (STM32H7, mps2-an500), float on a single-precision one (STM32F7's
# fpv5-sp-d16: double arithmetic there would be software, so it must not be
# used: McuReplay.float counts the software double routines the replay calls).
set(fpu_double "")
set(fpu_float -mfpu=fpv5-sp-d16)
target_compile_options(l_nmpc_float_model PRIVATE ${fpu_float})
foreach(lib l_nmpc_model l_nmpc_float_model)
  set_target_properties(${lib} PROPERTIES POSITION_INDEPENDENT_CODE OFF)
endforeach()

foreach(scalar double float)
  # Start-up and semihosting, for this FPU.
  add_library(mcu_runtime_${scalar} OBJECT ${targets}/cortex_m7/startup.cpp ${targets}/cortex_m7/semihosting.cpp)
  target_include_directories(mcu_runtime_${scalar} PUBLIC ${targets}/cortex_m7)
  target_compile_options(mcu_runtime_${scalar} PUBLIC ${fpu_${scalar}})
  target_link_options(mcu_runtime_${scalar} INTERFACE ${fpu_${scalar}} -L${targets}/cortex_m7)

  # The replay: the recorded inputs as constant data, the L-NMPC over them.
  set(data ${CMAKE_CURRENT_BINARY_DIR}/replay_data_${scalar})
  add_custom_command(OUTPUT ${data}/replay_data.hpp ${data}/replay_data.cpp
    COMMAND ${NMPC_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/gen_replay_data.py ${inputs} --first ${NMPC_REPLAY_FIRST}
            --count ${NMPC_REPLAY_SAMPLES} --scalar ${scalar} --out ${data}
    DEPENDS ${inputs} ${CMAKE_CURRENT_SOURCE_DIR}/gen_replay_data.py
    COMMENT "gen_replay_data.py: ${NMPC_REPLAY_SAMPLES} samples (${scalar})"
    VERBATIM)
  add_library(mcu_replay_${scalar} OBJECT replay_image.cpp ${data}/replay_data.cpp)
  target_include_directories(mcu_replay_${scalar} PRIVATE ${data} ${CMAKE_CURRENT_SOURCE_DIR})
  if(scalar STREQUAL "float")
    target_compile_definitions(mcu_replay_${scalar} PRIVATE MCU_L_NMPC_FLOAT)
    # Every software double routine counted (count_double_calls.cpp, the same list).
    target_sources(mcu_replay_${scalar} PRIVATE count_double_calls.cpp)
    set(routines __aeabi_dadd __aeabi_dsub __aeabi_drsub __aeabi_dmul __aeabi_ddiv __aeabi_dcmpeq __aeabi_dcmplt __aeabi_dcmple __aeabi_dcmpge __aeabi_dcmpgt __aeabi_dcmpun __aeabi_f2d __aeabi_d2f __aeabi_i2d __aeabi_ui2d __aeabi_l2d __aeabi_ul2d __aeabi_d2iz __aeabi_d2uiz __aeabi_d2lz __aeabi_d2ulz __adddf3 __subdf3 __muldf3 __divdf3 __extendsfdf2 __truncdfsf2)
    list(TRANSFORM routines PREPEND "LINKER:--wrap=")
    target_link_options(mcu_replay_${scalar} INTERFACE ${routines})
    target_link_libraries(mcu_replay_${scalar} PUBLIC l_nmpc_float_model nmpc_engine mcu_runtime_${scalar})
  else()
    target_link_libraries(mcu_replay_${scalar} PUBLIC l_nmpc_model nmpc_engine mcu_runtime_${scalar})
  endif()
endforeach()

# mcu_image(NAME BOARD SCRIPT SCALAR): the replay of SCALAR as NAME.elf,
# linked with firmware/targets/BOARD/SCRIPT, a map file NAME.map beside it.
# (Object libraries give their objects to the targets that link them directly.)
function(mcu_image name board script scalar)
  add_executable(${name})
  target_link_libraries(${name} PRIVATE mcu_replay_${scalar} mcu_runtime_${scalar})
  set_target_properties(${name} PROPERTIES SUFFIX .elf LINK_DEPENDS
    "${targets}/${board}/${script};${targets}/${board}/tcm_sections.ld;${targets}/cortex_m7/sections.ld")
  target_link_options(${name} PRIVATE -L${targets}/${board} -T${script} -Wl,-Map=$<TARGET_FILE_DIR:${name}>/${name}.map)
endfunction()
add_executable(hello hello.cpp)
target_link_libraries(hello PRIVATE mcu_runtime_double)
set_target_properties(hello PROPERTIES SUFFIX .elf)
target_link_options(hello PRIVATE -L${targets}/mps2_an500 -Tmps2_an500.ld -Wl,-Map=$<TARGET_FILE_DIR:hello>/hello.map)
mcu_image(l_nmpc_double mps2_an500 mps2_an500.ld double)
mcu_image(l_nmpc_float mps2_an500 mps2_an500.ld float)
mcu_image(l_nmpc_double_stm32h743 stm32h743 stm32h743.ld double)
mcu_image(l_nmpc_double_stm32h743_too_small stm32h743 stm32h743_too_small.ld double)
set_target_properties(l_nmpc_double_stm32h743_too_small PROPERTIES EXCLUDE_FROM_ALL ON)

# The split cascade's microcontroller program (link_image.cpp): the flight
# loop's L-NMPC behind UART0, framed serial protocol (firmware/protocol/).
set(fw ${PROJECT_SOURCE_DIR}/firmware)
add_executable(l-nmpc-link link_image.cpp ${targets}/mps2_an500/cmsdk_uart.cpp ${fw}/protocol/serial_frame.cpp
  ${fw}/protocol/low_level_messages.cpp ${fw}/protocol/sitl_protocol.cpp ${PROJECT_SOURCE_DIR}/src/allocation.cpp)
target_include_directories(l-nmpc-link PRIVATE ${targets}/mps2_an500 ${fw} ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(l-nmpc-link PRIVATE l_nmpc_model nmpc_engine mcu_runtime_double)
set_target_properties(l-nmpc-link PROPERTIES SUFFIX .elf LINK_DEPENDS
  "${targets}/mps2_an500/mps2_an500.ld;${targets}/mps2_an500/tcm_sections.ld;${targets}/cortex_m7/sections.ld")
target_link_options(l-nmpc-link PRIVATE -L${targets}/mps2_an500 -Tmps2_an500.ld
  -Wl,-Map=$<TARGET_FILE_DIR:l-nmpc-link>/l-nmpc-link.map)

# --- tests (ctest under qemu-system-arm) -------------------------------------
set(qemu ${NMPC_QEMU_SYSTEM_ARM} -M mps2-an500 -nographic -monitor none -serial none
         -semihosting-config enable=on,target=native)
add_test(NAME McuImage.hello COMMAND ${qemu} -kernel $<TARGET_FILE:hello>)
set_tests_properties(McuImage.hello PROPERTIES PASS_REGULAR_EXPRESSION "hello from the Cortex-M7: 0.5\\*3\\+0.25 = 175/100"
                     TIMEOUT 60)
foreach(image hello l_nmpc_double l_nmpc_float l_nmpc_double_stm32h743 l-nmpc-link)
  add_test(NAME McuImage.${image}_no_heap
    COMMAND ${NMPC_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_map.py $<TARGET_FILE_DIR:${image}>/${image}.map)
endforeach()
add_test(NAME McuImage.stm32h743_overflow_fails
  COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target l_nmpc_double_stm32h743_too_small)
set_tests_properties(McuImage.stm32h743_overflow_fails PROPERTIES
  PASS_REGULAR_EXPRESSION "region `ITCM' overflowed" FAIL_REGULAR_EXPRESSION "Linking CXX executable.*\n.*Build completed"
  RUN_SERIAL ON TIMEOUT 300)
# The short replay of the test: 100 samples from 950 (the step at 1000).
set(NMPC_REPLAY_TEST_FIRST 950 CACHE STRING "first sample of the replay test")
set(NMPC_REPLAY_TEST_SAMPLES 100 CACHE STRING "samples of the replay test")
string(JOIN " " qemu_line ${qemu})
foreach(scalar double float)
  add_test(NAME McuReplay.${scalar}
    COMMAND ${NMPC_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/replay_test.py --scalar ${scalar}
            --image $<TARGET_FILE:l_nmpc_${scalar}> --host-replay ${NMPC_HOST_L_NMPC_REPLAY} --inputs ${inputs}
            --image-first ${NMPC_REPLAY_FIRST} --first ${NMPC_REPLAY_TEST_FIRST} --count ${NMPC_REPLAY_TEST_SAMPLES}
            --qemu "${qemu_line}")
  set_tests_properties(McuReplay.${scalar} PROPERTIES TIMEOUT 300)
endforeach()

# The split cascade in the loop (tests/firmware/split_sitl_test.py): the host's
# tricopter-fc (NMHE + H-NMPC) and tricopter-sim's plant, this image's L-NMPC
# under qemu-system-arm behind its UART: a short flight, and the MCU killed in
# flight (the supervisor's answer). The full square: scripts/split_sitl.sh.
get_filename_component(_host_build ${NMPC_HOST_SIM} DIRECTORY)
set(NMPC_HOST_FC "${_host_build}/../firmware/tricopter-fc" CACHE FILEPATH "host tricopter-fc (the split cascade's test)")
if(EXISTS "${NMPC_HOST_FC}")
  foreach(check short mcu_killed)
    add_test(NAME McuSplit.${check}
      COMMAND ${NMPC_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/firmware/split_sitl_test.py ${check}
              --sim ${NMPC_HOST_SIM} --fc ${NMPC_HOST_FC} --mcu-image $<TARGET_FILE:l-nmpc-link>
              --qemu ${NMPC_QEMU_SYSTEM_ARM} --config ${PROJECT_SOURCE_DIR}/config
              --work ${CMAKE_CURRENT_BINARY_DIR}/split-${check})
    set_tests_properties(McuSplit.${check} PROPERTIES TIMEOUT 300)
  endforeach()
else()
  message(STATUS "McuSplit tests: off (no host tricopter-fc at '${NMPC_HOST_FC}')")
endif()
