# nmpc-bench runs as a test in its quick form (few steps, every forced path):
# its figures must be there and consistent and its solutions match Ipopt's
# (check_bench_json.py). Its timings are never judged by a test.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME Bench.Quick
  COMMAND sh -c "\"$0\" --steps 200 --worst-case --json \"$1\" >/dev/null && \"$2\" \"$3\" \"$1\""
    $<TARGET_FILE:nmpc-bench> ${CMAKE_CURRENT_BINARY_DIR}/bench-quick.json
    ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_bench_json.py)
