# Sourced by build_interfaces.sh and build_vendor_msgs.sh: the one way a message package's
# CMake project is built and installed into the project venv (no colcon, nothing to source at
# run time). Defines a function only; sourcing it runs nothing.

cmake_into_venv() {  # PACKAGE_DIR VENV BUILD_DIR: configure, build and install PACKAGE_DIR
  local pkg="$1" venv="$2" build="$3" py="$2/bin/python"
  mkdir -p "$build"
  (
    # cmake and the rosidl generators run from the venv: its bin first, the bootstrap hook's
    # LD_LIBRARY_PATH for the generator libraries, the venv prefix as the only ament prefix
    export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv" \
      CMAKE_PREFIX_PATH="$venv" LD_LIBRARY_PATH="$venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    unset _ROS_WHEELS_BOOTSTRAP_COMPLETE || true
    cd "$build"
    cmake "$pkg" -DCMAKE_INSTALL_PREFIX="$venv" -DCMAKE_BUILD_TYPE=Release \
      -DPython3_EXECUTABLE="$py" -DPYTHON_EXECUTABLE="$py" -DBUILD_TESTING=OFF \
      -Wno-dev > "$build/cmake.log" 2>&1 || { tail -40 "$build/cmake.log" >&2; exit 1; }
    make -j"$(nproc)" > "$build/make.log" 2>&1 || { tail -40 "$build/make.log" >&2; exit 1; }
    make install > "$build/install.log" 2>&1 || { tail -40 "$build/install.log" >&2; exit 1; }
  )
}
