# Cross build for 64-bit Windows with MinGW-w64 (Debian: apt-get install gcc-mingw-w64-x86-64):
#   cmake -S fmu_controller/c -B build-win64 -DCMAKE_TOOLCHAIN_FILE=$PWD/fmu_controller/c/cmake/toolchain-mingw64.cmake \
#         -DGENERATED_DIR=... -DFMI_HEADERS=...
# The shared libraries are <model identifier>.dll, for the FMU's binaries/win64 (FMI 2) or
# binaries/x86_64-windows (FMI 3) folder.
set(CMAKE_SYSTEM_NAME Windows)
set(CMAKE_SYSTEM_PROCESSOR x86_64)
set(CMAKE_C_COMPILER x86_64-w64-mingw32-gcc)
set(CMAKE_RC_COMPILER x86_64-w64-mingw32-windres)
set(CMAKE_FIND_ROOT_PATH /usr/x86_64-w64-mingw32)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
