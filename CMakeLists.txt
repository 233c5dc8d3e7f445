# The binary wheel's build (scikit-build-core runs it; see pyproject.toml): the project's own
# builder makes the shipped FMUs and the compiled kernels (python -m cosim.app.prebuild, the
# code paths of `cosim build` and of a first run, hence the same bytes), and they are installed
# into the wheel beside the Python packages. An editable install builds nothing here: a
# checkout builds its FMUs into ./fmus as it runs.
cmake_minimum_required(VERSION 3.18)
project(robot_cosim LANGUAGES NONE)

if(NOT SKBUILD_STATE STREQUAL "wheel")
  return()
endif()

find_package(Python COMPONENTS Interpreter REQUIRED)
set(PREBUILT "${CMAKE_CURRENT_BINARY_DIR}/prebuilt")
add_custom_target(prebuilt ALL
  COMMAND "${CMAKE_COMMAND}" -E rm -rf "${PREBUILT}"
  # -m from the source folder puts it first on sys.path; PYTHONPATH stays as the installer set
  # it (pip's isolated build environment is on it)
  COMMAND "${Python_EXECUTABLE}" -m cosim.app.prebuild "${PREBUILT}"
  WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
  COMMENT "Building the shipped FMUs and the compiled kernels"
  VERBATIM USES_TERMINAL)
install(DIRECTORY "${PREBUILT}/" DESTINATION ".")
