# Builds each model into an FMI 2.0 co-simulation FMU: <FMU_OUTPUT_DIR>/<Name>.fmu with modelDescription.xml
# (generated from the model's variable table), binaries/<platform>/<Name>.so and sources/.
# With SEAAIR_TEST_FMUS (default ON), also the test fixtures of testing/ into TEST_FMU_OUTPUT_DIR.
cmake_minimum_required(VERSION 3.16)
project(seaair_fmus C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra -Werror)

# The FMI headers come from fmpy (fmpy/c-code), not retyped here.
set(FMI_HEADERS_DIR "" CACHE PATH "Folder holding fmi2Functions.h (fmpy's c-code folder)")
if(NOT FMI_HEADERS_DIR)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  execute_process(
    COMMAND ${Python3_EXECUTABLE} -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))"
    OUTPUT_VARIABLE FMI_HEADERS_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "fmpy not found: pass -DFMI_HEADERS_DIR=.../fmpy/c-code or install fmpy")
  endif()
endif()
if(NOT EXISTS ${FMI_HEADERS_DIR}/fmi2Functions.h)
  message(FATAL_ERROR "fmi2Functions.h not found in FMI_HEADERS_DIR=${FMI_HEADERS_DIR}")
endif()

set(FMU_OUTPUT_DIR ${CMAKE_BINARY_DIR}/fmus CACHE PATH "Where the .fmu files go")
set(TEST_FMU_OUTPUT_DIR ${FMU_OUTPUT_DIR}/testing CACHE PATH "Where the test-fixture .fmu files go")
# A wheel (scikit-build-core) installs the FMUs where the shipped systems refer to them: the SSP layout,
# resources/ beside the .ssd files, inside the seaair package.
option(SEAAIR_INSTALL_FMUS "Install the model FMUs (for a Python wheel)" OFF)
set(SEAAIR_FMU_INSTALL_DIR seaair/scenarios/systems/resources CACHE STRING "Install folder of the FMUs")
set(FMI_HEADERS fmi2Functions.h fmi2FunctionTypes.h fmi2TypesPlatform.h)
set(COMMON_HEADERS fmu_model.h fmu_units.h ode.h)
set(FMU_PLATFORM linux64)
if(APPLE)
  set(FMU_PLATFORM darwin64)
elseif(WIN32)
  set(FMU_PLATFORM win64)
endif()

# add_fmu(NAME SOURCE [INCLUDED...]): INCLUDED are further model files SOURCE #includes (eddy128.c includes
# eddy.c): shipped in sources/ beside it and part of the GUID, not compiled on their own.
function(add_fmu NAME SOURCE)
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/${SOURCE})
  get_filename_component(src_name ${SOURCE} NAME)
  set(gen ${CMAKE_BINARY_DIR}/${NAME}/generated)
  set(included)
  foreach(f ${ARGN})
    list(APPEND included ${CMAKE_CURRENT_SOURCE_DIR}/${f})
  endforeach()
  # The GUID follows the model's equations and variable table: it changes when they change.
  if(included)
    set(text "")
    foreach(f ${src} ${included})
      file(READ ${f} part)
      string(APPEND text "${part}")
    endforeach()
    string(SHA1 hash "${text}")
  else()
    file(SHA1 ${src} hash)
  endif()
  string(SUBSTRING ${hash} 0 8 h1)
  string(SUBSTRING ${hash} 8 4 h2)
  string(SUBSTRING ${hash} 12 4 h3)
  string(SUBSTRING ${hash} 16 4 h4)
  string(SUBSTRING ${hash} 20 12 h5)
  set(MODEL_GUID "{${h1}-${h2}-${h3}-${h4}-${h5}}")
  file(WRITE ${gen}/model_guid.h.in "#define MODEL_GUID \"${MODEL_GUID}\"\n")
  configure_file(${gen}/model_guid.h.in ${gen}/model_guid.h COPYONLY)

  set(includes ${CMAKE_CURRENT_SOURCE_DIR}/common ${FMI_HEADERS_DIR} ${gen})
  add_library(${NAME} SHARED common/fmi2_glue.c ${SOURCE})
  target_include_directories(${NAME} PRIVATE ${includes})
  target_link_libraries(${NAME} PRIVATE m)
  set_target_properties(${NAME} PROPERTIES PREFIX "" C_VISIBILITY_PRESET hidden)

  add_executable(${NAME}_model_description common/gen_model_description.c ${SOURCE})
  target_include_directories(${NAME}_model_description PRIVATE ${includes})
  target_link_libraries(${NAME}_model_description PRIVATE m)

  set(stage ${CMAKE_BINARY_DIR}/${NAME}/fmu)
  set(fmu ${FMU_OUTPUT_DIR}/${NAME}.fmu)
  set(sources_copy)
  foreach(h ${FMI_HEADERS})
    list(APPEND sources_copy ${FMI_HEADERS_DIR}/${h})
  endforeach()
  foreach(h ${COMMON_HEADERS} fmi2_glue.c)
    list(APPEND sources_copy ${CMAKE_CURRENT_SOURCE_DIR}/common/${h})
  endforeach()
  list(APPEND sources_copy ${src} ${included} ${gen}/model_guid.h)
  set(MODEL_NAME ${NAME})
  set(MODEL_SOURCE ${src_name})
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/common/buildDescription.xml.in ${gen}/buildDescription.xml @ONLY)
  configure_file(${CMAKE_CURRENT_SOURCE_DIR}/common/sources_CMakeLists.txt.in ${gen}/CMakeLists.txt @ONLY)
  list(APPEND sources_copy ${gen}/buildDescription.xml ${gen}/CMakeLists.txt)

  add_custom_command(
    OUTPUT ${fmu}
    COMMAND ${CMAKE_COMMAND} -E rm -rf ${stage}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${stage}/binaries/${FMU_PLATFORM} ${stage}/sources ${FMU_OUTPUT_DIR}
    COMMAND $<TARGET_FILE:${NAME}_model_description> ${stage}/modelDescription.xml fmi2_glue.c ${src_name}
    COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:${NAME}> ${stage}/binaries/${FMU_PLATFORM}/
    COMMAND ${CMAKE_COMMAND} -E copy ${sources_copy} ${stage}/sources/
    COMMAND ${CMAKE_COMMAND} -E rm -f ${fmu}
    COMMAND ${CMAKE_COMMAND} -E chdir ${stage} ${CMAKE_COMMAND} -E tar cf ${fmu} --format=zip
            modelDescription.xml binaries sources
    DEPENDS ${NAME} ${NAME}_model_description ${sources_copy}
    COMMENT "Packaging ${fmu}"
    VERBATIM)
  add_custom_target(${NAME}_fmu ALL DEPENDS ${fmu})
  if(SEAAIR_INSTALL_FMUS)
    install(FILES ${fmu} DESTINATION ${SEAAIR_FMU_INSTALL_DIR})
  endif()
endfunction()

add_fmu(USV usv/usv.c)
add_fmu(Eddy eddy/eddy.c)
add_fmu(UAV uav/uav.c)
# The same Eddy model with 128 probes declared (n_probes of them evaluated every step), for fleet systems.
add_fmu(Eddy128 eddy/eddy128.c eddy/eddy.c)

# The compiled stepping loop (orchestrator/native_loop.py): a plain shared library, libseaair_loop.so, beside
# the model FMUs (FMU_OUTPUT_DIR; in a wheel SEAAIR_FMU_INSTALL_DIR), where the master looks for it. No FMA
# contraction: its arithmetic must be the Python master's, bit for bit.
add_library(seaair_loop SHARED loop/seaair_loop.c)
target_include_directories(seaair_loop PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/loop ${FMI_HEADERS_DIR})
target_compile_options(seaair_loop PRIVATE -ffp-contract=off)
target_link_libraries(seaair_loop PRIVATE m)
set_target_properties(seaair_loop PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${FMU_OUTPUT_DIR})
if(SEAAIR_INSTALL_FMUS)
  install(TARGETS seaair_loop LIBRARY DESTINATION ${SEAAIR_FMU_INSTALL_DIR})
endif()

# The benchmarks' C floor (fmus/bench/c_floor.c, driven by bench/c_floor.py): the FMI calls of a step in a
# plain C loop, what bench/cosim_step.py and bench/scaling.py compare the master with. A build-tree library,
# <build>/bench/libseaair_c_floor.so (`make fmus`: build/cmake/bench/), never installed.
option(SEAAIR_BENCH_LIBS "Also build the benchmarks' C floor library into <build>/bench" ON)
if(SEAAIR_BENCH_LIBS)
  add_library(seaair_c_floor SHARED bench/c_floor.c)
  target_include_directories(seaair_c_floor PRIVATE ${FMI_HEADERS_DIR})
  target_compile_options(seaair_c_floor PRIVATE -ffp-contract=off)
  set_target_properties(seaair_c_floor PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endif()

# Test fixtures (a partner-style FMI 2.0 USV with fault injection, a minimal FMI 3.0 FMU), packaged apart
# into TEST_FMU_OUTPUT_DIR: see testing/CMakeLists.txt. They are not models and are not shipped.
option(SEAAIR_TEST_FMUS "Also build the test-fixture FMUs of fmus/testing into TEST_FMU_OUTPUT_DIR" ON)
if(SEAAIR_TEST_FMUS)
  add_subdirectory(testing)
endif()
