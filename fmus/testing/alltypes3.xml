<?xml version="1.0" encoding="UTF-8"?>
<!-- Test fixture, not a seaair model: an FMI 3.0 co-simulation FMU with a variable of every type, arrays,
     a structural parameter and a termination request (see alltypes3.c). Written by hand; the
     instantiationToken must equal INSTANTIATION_TOKEN in alltypes3.c. -->
<fmiModelDescription
  fmiVersion="3.0"
  modelName="AllTypes3"
  instantiationToken="{6f1c9a2e-4b7d-4e3a-9c58-2d0e7b1a4f93}"
  description="Test fixture: every FMI 3.0 type fed through (out = in), arrays, terminate request at terminate_at"
  generationTool="seaair test fixture (hand-written)"
  variableNamingConvention="flat">
  <CoSimulation
    modelIdentifier="AllTypes3"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true"
    canSerializeFMUState="false"
    canReturnEarlyAfterIntermediateUpdate="false"
    hasEventMode="false"/>
  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <EnumerationType name="Mode">
      <Item name="off" value="1"/>
      <Item name="on" value="2"/>
      <Item name="auto" value="3"/>
    </EnumerationType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: rejected calls and values"/>
    <Category name="logEvents" description="The termination request"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.5"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"
             description="Simulation time"/>
    <Float64 name="terminate_at" valueReference="1" causality="parameter" variability="fixed" unit="s" start="9"
             description="The fmi3DoStep reaching this time sets terminateSimulation"/>
    <UInt64 name="n_ids" valueReference="2" causality="structuralParameter" variability="fixed" start="3"
            description="Size of ids_in and ids_out (fixed: the model has no configuration mode)"/>
    <Boolean name="terminate_with_discard" valueReference="3" causality="parameter" variability="fixed"
             start="false" description="The termination request also returns fmi3Discard"/>
    <Float64 name="f64_in" valueReference="10" causality="input" variability="continuous" unit="m" start="0"
             description="Float64 input"/>
    <Float64 name="f64_out" valueReference="30" causality="output" variability="continuous" unit="m"
             description="= f64_in"/>
    <Float32 name="f32_in" valueReference="11" causality="input" variability="continuous" unit="m" start="0"
             description="Float32 input"/>
    <Float32 name="f32_out" valueReference="31" causality="output" variability="continuous" unit="m"
             description="= f32_in"/>
    <Int8 name="i8_in" valueReference="12" causality="input" variability="discrete" start="0"
          description="Int8 input"/>
    <Int8 name="i8_out" valueReference="32" causality="output" variability="discrete"
          description="= i8_in"/>
    <UInt8 name="u8_in" valueReference="13" causality="input" variability="discrete" start="0"
           description="UInt8 input"/>
    <UInt8 name="u8_out" valueReference="33" causality="output" variability="discrete"
           description="= u8_in"/>
    <Int16 name="i16_in" valueReference="14" causality="input" variability="discrete" start="0"
           description="Int16 input"/>
    <Int16 name="i16_out" valueReference="34" causality="output" variability="discrete"
           description="= i16_in"/>
    <UInt16 name="u16_in" valueReference="15" causality="input" variability="discrete" start="0"
            description="UInt16 input"/>
    <UInt16 name="u16_out" valueReference="35" causality="output" variability="discrete"
            description="= u16_in"/>
    <Int32 name="i32_in" valueReference="16" causality="input" variability="discrete" start="0"
           description="Int32 input"/>
    <Int32 name="i32_out" valueReference="36" causality="output" variability="discrete"
           description="= i32_in"/>
    <UInt32 name="u32_in" valueReference="17" causality="input" variability="discrete" start="0"
            description="UInt32 input"/>
    <UInt32 name="u32_out" valueReference="37" causality="output" variability="discrete"
            description="= u32_in"/>
    <Int64 name="i64_in" valueReference="18" causality="input" variability="discrete" start="0"
           description="Int64 input"/>
    <Int64 name="i64_out" valueReference="38" causality="output" variability="discrete"
           description="= i64_in"/>
    <UInt64 name="u64_in" valueReference="19" causality="input" variability="discrete" start="0"
            description="UInt64 input"/>
    <UInt64 name="u64_out" valueReference="39" causality="output" variability="discrete"
            description="= u64_in"/>
    <Boolean name="bool_in" valueReference="20" causality="input" variability="discrete" start="false"
             description="Boolean input"/>
    <Boolean name="bool_out" valueReference="40" causality="output" variability="discrete"
             description="= bool_in"/>
    <Enumeration name="enum_in" valueReference="21" declaredType="Mode" causality="input" variability="discrete"
                 start="1" description="Enumeration input (read and written as Int64)"/>
    <Enumeration name="enum_out" valueReference="41" declaredType="Mode" causality="output" variability="discrete"
                 description="= enum_in"/>
    <String name="str_in" valueReference="22" causality="input" variability="discrete"
            description="String input (at most 255 bytes)">
      <Start value=""/>
    </String>
    <String name="str_out" valueReference="42" causality="output" variability="discrete" description="= str_in"/>
    <Binary name="bin_in" valueReference="23" causality="input" variability="discrete" maxSize="256"
            description="Binary input (at most 256 bytes)">
      <Start value=""/>
    </Binary>
    <Binary name="bin_out" valueReference="43" causality="output" variability="discrete" description="= bin_in"/>
    <Float64 name="matrix_in" valueReference="24" causality="input" variability="continuous" start="1 2 3 4 5 6"
             description="A 2 x 3 matrix, row-major">
      <Dimension start="2"/>
      <Dimension start="3"/>
    </Float64>
    <Float64 name="matrix_out" valueReference="44" causality="output" variability="continuous"
             description="= matrix_in">
      <Dimension start="2"/>
      <Dimension start="3"/>
    </Float64>
    <UInt64 name="ids_in" valueReference="25" causality="input" variability="discrete" start="1 2 3"
            description="n_ids identifiers">
      <Dimension valueReference="2"/>
    </UInt64>
    <UInt64 name="ids_out" valueReference="45" causality="output" variability="discrete" description="= ids_in">
      <Dimension valueReference="2"/>
    </UInt64>
    <Int32 name="steps" valueReference="50" causality="output" variability="discrete"
           description="Number of fmi3DoStep calls since initialization"/>
  </ModelVariables>
  <ModelStructure>
    <!-- direct feedthrough: every <type>_out follows its <type>_in at once -->
    <Output valueReference="30" dependencies="10"/>
    <Output valueReference="31" dependencies="11"/>
    <Output valueReference="32" dependencies="12"/>
    <Output valueReference="33" dependencies="13"/>
    <Output valueReference="34" dependencies="14"/>
    <Output valueReference="35" dependencies="15"/>
    <Output valueReference="36" dependencies="16"/>
    <Output valueReference="37" dependencies="17"/>
    <Output valueReference="38" dependencies="18"/>
    <Output valueReference="39" dependencies="19"/>
    <Output valueReference="40" dependencies="20"/>
    <Output valueReference="41" dependencies="21"/>
    <Output valueReference="42" dependencies="22"/>
    <Output valueReference="43" dependencies="23"/>
    <Output valueReference="44" dependencies="24"/>
    <Output valueReference="45" dependencies="25"/>
    <Output valueReference="50" dependencies=""/>
    <InitialUnknown valueReference="30" dependencies="10"/>
    <InitialUnknown valueReference="31" dependencies="11"/>
    <InitialUnknown valueReference="32" dependencies="12"/>
    <InitialUnknown valueReference="33" dependencies="13"/>
    <InitialUnknown valueReference="34" dependencies="14"/>
    <InitialUnknown valueReference="35" dependencies="15"/>
    <InitialUnknown valueReference="36" dependencies="16"/>
    <InitialUnknown valueReference="37" dependencies="17"/>
    <InitialUnknown valueReference="38" dependencies="18"/>
    <InitialUnknown valueReference="39" dependencies="19"/>
    <InitialUnknown valueReference="40" dependencies="20"/>
    <InitialUnknown valueReference="41" dependencies="21"/>
    <InitialUnknown valueReference="42" dependencies="22"/>
    <InitialUnknown valueReference="43" dependencies="23"/>
    <InitialUnknown valueReference="44" dependencies="24"/>
    <InitialUnknown valueReference="45" dependencies="25"/>
    <InitialUnknown valueReference="50" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
