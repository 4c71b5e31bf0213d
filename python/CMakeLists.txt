# The Python extension module `lrft` (pybind11): lrft's tokenizer, rewards and GRPO math on numpy
# arrays, and reward-function objects for TRL's GRPOTrainer and verl. See docs/python.md.
#
#   target lrft_python     builds <build>/python/lrft.<abi>.so and the package <build>/python/lrft/
#                          (import with PYTHONPATH=<build>/python)
#   ctest -L python        runs python/tests/test_*.py with pytest against the built package
#   cmake --install <build> --component python   installs the package into Python's site-packages

set(LRFT_PYTHON "/usr/bin/python3" CACHE FILEPATH "The Python with numpy and scipy for reference tests")
set(Python_EXECUTABLE "${LRFT_PYTHON}" CACHE FILEPATH "The Python the extension module is built for")
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(FATAL_ERROR "lrft: LRFT_BUILD_PYTHON is ON but pybind11 was not found; install pybind11-dev "
                      "(scripts/setup-deps does) or configure with -DLRFT_BUILD_PYTHON=OFF")
endif()

file(GLOB LRFT_PYTHON_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
# NO_EXTRAS: no link-time optimization (it doubles the build on a small CI machine; the hot
# loops are in lrft's headers, compiled with the module's own optimization flags).
pybind11_add_module(lrft_python NO_EXTRAS ${LRFT_PYTHON_SOURCES})
set_target_properties(lrft_python PROPERTIES
  OUTPUT_NAME lrft
  LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}")
target_include_directories(lrft_python PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src")
target_link_libraries(lrft_python PRIVATE lrft::lrft)
# A unity build where LRFT_UNITY is on (the presets; scripts/test passes it on to the pip install,
# whose batch is the same text in a build folder of the same depth, so ccache serves it):
# one unit of the six files takes 40 % of their CPU apart (docs/building.md).
lrft_project_target(lrft_python)

# The package lrft as pip installs it (python/lrft: __init__.py, the pure-Python parts such as
# FastProcessor, the stubs), laid out in the build tree as <build>/python/lrft/ with links to the
# sources and to the module, so that PYTHONPATH=<build>/python imports the whole package (a
# package directory takes precedence over the module file beside it, which setup.py copies).
file(GLOB LRFT_PYTHON_PACKAGE_FILES CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/lrft/*.py" "${CMAKE_CURRENT_SOURCE_DIR}/lrft/*.pyi"
  "${CMAKE_CURRENT_SOURCE_DIR}/lrft/py.typed")
set(lrft_python_package "${CMAKE_CURRENT_BINARY_DIR}/lrft")
file(MAKE_DIRECTORY "${lrft_python_package}")
foreach(package_file IN LISTS LRFT_PYTHON_PACKAGE_FILES)
  get_filename_component(package_file_name "${package_file}" NAME)
  file(CREATE_LINK "${package_file}" "${lrft_python_package}/${package_file_name}" SYMBOLIC)
endforeach()
add_custom_command(TARGET lrft_python POST_BUILD
  COMMAND "${CMAKE_COMMAND}" -E create_symlink "../$<TARGET_FILE_NAME:lrft_python>"
          "${lrft_python_package}/$<TARGET_FILE_NAME:lrft_python>"
  VERBATIM)

# Installed only on request (cmake --install <build> --component python), so that installing the
# headers never needs the module built; the package lrft (its Python files, stubs and the module
# as lrft/lrft.<abi>.so), as pip installs it. The default destination is the platform directory of
# the Python it was built for, relative to the install prefix (Debian: lib/python3.X/dist-packages).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import sysconfig; print(sysconfig.get_path('platlib', vars={'base': '', 'platbase': ''}).lstrip('/'))"
  OUTPUT_VARIABLE lrft_python_platlib OUTPUT_STRIP_TRAILING_WHITESPACE)
if(lrft_python_platlib MATCHES "^local/")
  string(REGEX REPLACE "^local/" "" lrft_python_platlib "${lrft_python_platlib}")
endif()
set(LRFT_PYTHON_INSTALL_DIR "${lrft_python_platlib}" CACHE PATH
    "Where `cmake --install --component python` puts the module, relative to the prefix")
install(TARGETS lrft_python LIBRARY DESTINATION "${LRFT_PYTHON_INSTALL_DIR}/lrft"
        COMPONENT python EXCLUDE_FROM_ALL OPTIONAL)
install(FILES ${LRFT_PYTHON_PACKAGE_FILES} DESTINATION "${LRFT_PYTHON_INSTALL_DIR}/lrft"
        COMPONENT python EXCLUDE_FROM_ALL)

# One CTest test per python/tests/test_*.py, run with pytest against the module just built.
# pytest exits 5 when it collects no test; like every other non-zero status it fails the test.
if(LRFT_BUILD_TESTS)
  set(lrft_python_env
    "PYTHONPATH=$<TARGET_FILE_DIR:lrft_python>"
    "PYTHONDONTWRITEBYTECODE=1"
    "LRFT_DATA_DIR=${PROJECT_SOURCE_DIR}/data"
    # Hugging Face tokenizers (npm), installed into the build tree by tests/CMakeLists.txt.
    "LRFT_NODE=${LRFT_NODE}"
    "LRFT_NODE_MODULES=${CMAKE_BINARY_DIR}/reference-node/node_modules")
  if(TARGET lrft_cli)
    list(APPEND lrft_python_env "LRFT_CLI=$<TARGET_FILE:lrft_cli>")
  endif()
  file(GLOB lrft_python_tests CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py")
  foreach(test_file IN LISTS lrft_python_tests)
    get_filename_component(test_name "${test_file}" NAME_WE)
    # test_cli.py compares the module with the `lrft` command line, which exists only with examples.
    if(test_name STREQUAL "test_cli" AND NOT TARGET lrft_cli)
      continue()
    endif()
    add_test(NAME python/${test_name}
      COMMAND "${Python_EXECUTABLE}" -m pytest -q -p no:cacheprovider "${test_file}"
      WORKING_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}")
    set_tests_properties(python/${test_name} PROPERTIES LABELS "python" ENVIRONMENT "${lrft_python_env}")
  endforeach()
endif()
