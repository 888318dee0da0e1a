# Test fixtures, not models: FMUs written the way other exporters write them (one self-contained C file,
# a hand-written modelDescription.xml, nothing from ../common), with fault injection, so that the
# orchestrator is tested against FMUs it did not shape. They are packaged apart from the shipped models,
# into <TEST_FMU_OUTPUT_DIR>/<Name>.fmu, and no shipped system or scenario refers to them.

foreach(h fmi3Functions.h fmi3FunctionTypes.h fmi3PlatformTypes.h)
  if(NOT EXISTS ${FMI_HEADERS_DIR}/${h})
    message(FATAL_ERROR "${h} not found in FMI_HEADERS_DIR=${FMI_HEADERS_DIR} (needed by the FMI 3.0 test FMU; "
                        "configure with -DSEAAIR_TEST_FMUS=OFF to skip the test FMUs)")
  endif()
endforeach()

# FMI 3.0 names the binaries folder by a platform tuple (x86_64-linux), FMI 2.0 by linux64 etc.
string(TOLOWER "${CMAKE_SYSTEM_PROCESSOR}" fmi3_arch)
if(fmi3_arch MATCHES "^(amd64|x64)$")
  set(fmi3_arch x86_64)
elseif(fmi3_arch MATCHES "^arm64$")
  set(fmi3_arch aarch64)
endif()
if(APPLE)
  set(FMI3_PLATFORM ${fmi3_arch}-darwin)
elseif(WIN32)
  set(FMI3_PLATFORM ${fmi3_arch}-windows)
else()
  set(FMI3_PLATFORM ${fmi3_arch}-linux)
endif()

# add_foreign_fmu(NAME SOURCE XML FMI_MAJOR): NAME.fmu from one C file and its model description.
function(add_foreign_fmu NAME SOURCE XML FMI_MAJOR)
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/${SOURCE})
  set(xml ${CMAKE_CURRENT_SOURCE_DIR}/${XML})
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${src} ${xml})

  # Like many exporters, the GUID / instantiation token is written twice, in the XML and in the C file.
  # A mismatch would only show as a failed instantiation at run time; catch it here instead.
  file(READ ${xml} xml_text)
  string(REGEX MATCH "(guid|instantiationToken)=\"([^\"]+)\"" token_attr "${xml_text}")
  set(token ${CMAKE_MATCH_2})
  file(READ ${src} src_text)
  string(FIND "${src_text}" "\"${token}\"" found)
  if(token STREQUAL "" OR found EQUAL -1)
    message(FATAL_ERROR "${XML} declares ${token_attr}, but ${SOURCE} does not define the same string")
  endif()

  add_library(${NAME} SHARED ${src})
  target_include_directories(${NAME} PRIVATE ${FMI_HEADERS_DIR})
  target_link_libraries(${NAME} PRIVATE m)
  # the FMI headers mark the API functions visible; everything else stays inside the library
  set_target_properties(${NAME} PROPERTIES PREFIX "" C_VISIBILITY_PRESET hidden)

  if(FMI_MAJOR EQUAL 2)
    set(headers fmi2Functions.h fmi2FunctionTypes.h fmi2TypesPlatform.h)
    set(platform ${FMU_PLATFORM})
  else()
    set(headers fmi3Functions.h fmi3FunctionTypes.h fmi3PlatformTypes.h)
    set(platform ${FMI3_PLATFORM})
  endif()
  set(sources_copy ${src})
  foreach(h ${headers})
    list(APPEND sources_copy ${FMI_HEADERS_DIR}/${h})
  endforeach()
  if(FMI_MAJOR EQUAL 3)
    # FMI 3.0 lists an FMU's sources in sources/buildDescription.xml (FMI 2.0: <SourceFiles> in the XML)
    get_filename_component(src_name ${SOURCE} NAME)
    set(build_description ${CMAKE_CURRENT_BINARY_DIR}/${NAME}/buildDescription.xml)
    file(WRITE ${build_description}
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      "<fmiBuildDescription fmiVersion=\"3.0\">\n"
      "  <BuildConfiguration modelIdentifier=\"${NAME}\">\n"
      "    <SourceFileSet language=\"C99\">\n"
      "      <SourceFile name=\"${src_name}\"/>\n"
      "    </SourceFileSet>\n"
      "  </BuildConfiguration>\n"
      "</fmiBuildDescription>\n")
    list(APPEND sources_copy ${build_description})
  endif()

  set(stage ${CMAKE_CURRENT_BINARY_DIR}/${NAME}/fmu)
  set(fmu ${TEST_FMU_OUTPUT_DIR}/${NAME}.fmu)
  add_custom_command(
    OUTPUT ${fmu}
    COMMAND ${CMAKE_COMMAND} -E rm -rf ${stage}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${stage}/binaries/${platform} ${stage}/sources
            ${TEST_FMU_OUTPUT_DIR}
    COMMAND ${CMAKE_COMMAND} -E copy ${xml} ${stage}/modelDescription.xml
    COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:${NAME}> ${stage}/binaries/${platform}/
    COMMAND ${CMAKE_COMMAND} -E copy ${sources_copy} ${stage}/sources/
    COMMAND ${CMAKE_COMMAND} -E rm -f ${fmu}
    COMMAND ${CMAKE_COMMAND} -E chdir ${stage} ${CMAKE_COMMAND} -E tar cf ${fmu} --format=zip
            modelDescription.xml binaries sources
    DEPENDS ${NAME} ${xml} ${sources_copy}
    COMMENT "Packaging test fixture ${fmu}"
    VERBATIM)
  add_custom_target(${NAME}_fmu ALL DEPENDS ${fmu})
endfunction()

add_foreign_fmu(PartnerUSV partner_usv.c partner_usv.xml 2)
add_foreign_fmu(Counter3 counter3.c counter3.xml 3)
add_foreign_fmu(AllTypes3 alltypes3.c alltypes3.xml 3)
