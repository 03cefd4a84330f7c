# Cross build for 64-bit ARM Linux (Debian: apt-get install gcc-aarch64-linux-gnu):
#   cmake -S fmu_controller/c -B build-arm64 -DCMAKE_TOOLCHAIN_FILE=$PWD/fmu_controller/c/cmake/toolchain-aarch64-linux.cmake \
#         -DGENERATED_DIR=... -DFMI_HEADERS=...
# The shared libraries are <model identifier>.so, for the FMU's binaries/aarch64-linux
# (FMI 3) folder (FMI 2 has no standard name for it; tools use linux64 for x86-64 only).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_FIND_ROOT_PATH /usr/aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
