# A consumer project built against an installed libdfinenet (scripts/install-c.sh):
#   cmake -S examples/c-consumer -B build -DCMAKE_PREFIX_PATH=PREFIX [-DDFINENET_STATIC=ON]
#   cmake --build build && build/dfinenet_consumer depth.onnx pose.onnx
cmake_minimum_required(VERSION 3.16)
project(dfinenet_consumer C)

option(DFINENET_STATIC "link libdfinenet.a instead of libdfinenet.so" OFF)
find_package(dfinenet 0.1 REQUIRED CONFIG)

add_executable(dfinenet_consumer consumer.c)
set_target_properties(dfinenet_consumer PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON)
target_compile_options(dfinenet_consumer PRIVATE -Wall -Wextra -Wpedantic -Werror)
if(DFINENET_STATIC)
  target_link_libraries(dfinenet_consumer PRIVATE dfinenet::dfinenet_static m)
else()
  target_link_libraries(dfinenet_consumer PRIVATE dfinenet::dfinenet m)
endif()
