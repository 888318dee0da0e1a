<?xml version="1.0" encoding="UTF-8"?>
<!-- Test fixture, not a seaair model: the smallest FMI 3.0 co-simulation FMU (see counter3.c). Written by
     hand; the instantiationToken must equal INSTANTIATION_TOKEN in counter3.c. -->
<fmiModelDescription
  fmiVersion="3.0"
  modelName="Counter3"
  instantiationToken="{3b0d6f52-9a1e-4c77-8e25-c0a1f3d9b764}"
  description="Test fixture: y integrates u (dy/dt = u unless hold), steps counts fmi3DoStep calls"
  generationTool="seaair test fixture (hand-written)"
  variableNamingConvention="flat">
  <CoSimulation
    modelIdentifier="Counter3"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true"
    canSerializeFMUState="false"
    canReturnEarlyAfterIntermediateUpdate="false"
    hasEventMode="false"/>
  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: rejected calls and values"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"
             description="Simulation time"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" unit="m/s" start="0"
             description="Rate integrated into y"/>
    <Float64 name="y" valueReference="2" causality="output" variability="continuous" initial="calculated" unit="m"
             description="Integral of u since the start, plus y0"/>
    <Float64 name="y0" valueReference="3" causality="parameter" variability="fixed" unit="m" start="0"
             description="y at the start time"/>
    <Int32 name="steps" valueReference="4" causality="output" variability="discrete" initial="calculated"
           description="Number of fmi3DoStep calls since initialization"/>
    <Boolean name="hold" valueReference="5" causality="input" variability="discrete" start="false"
             description="While true, y does not change"/>
  </ModelVariables>
  <ModelStructure>
    <!-- no direct feedthrough: y and steps change only in fmi3DoStep -->
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="4" dependencies=""/>
    <InitialUnknown valueReference="2" dependencies="3"/>
    <InitialUnknown valueReference="4" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
