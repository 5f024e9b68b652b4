# Non-template code shared by the simulator and the firmware: control allocation, the cascade flight loop.

add_library(tricopter_allocation STATIC allocation.cpp)
target_include_directories(tricopter_allocation PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>)
