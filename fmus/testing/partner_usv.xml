<?xml version="1.0" encoding="UTF-8"?>
<!-- Test fixture, not a seaair model: a partner-style FMU (see partner_usv.c). Written by hand, the way
     an exporter writes it; the guid must equal MODEL_GUID in partner_usv.c. -->
<fmiModelDescription
  fmiVersion="2.0"
  modelName="PartnerUSV"
  guid="{8c4e2d7a-51b3-4f6e-a2d9-3e7b1c05f4a8}"
  description="Test fixture: a partner's kinematic surface vehicle (positions in km, no currents, no energy) with fault injection"
  generationTool="PartnerSim (seaair test fixture, hand-written)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="PartnerUSV"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="partner_usv.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="km">
      <BaseUnit m="1" factor="1000"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: rejected calls and values, injected failures"/>
    <Category name="logStatusDiscard" description="The discard_at_time termination request"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="100" stepSize="0.1"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="heading_setpoint" valueReference="0" causality="input" variability="continuous" description="Commanded heading, from east counter-clockwise">
      <Real unit="rad" start="0"/>
    </ScalarVariable>
    <!-- 2 --><ScalarVariable name="speed_setpoint" valueReference="1" causality="input" variability="continuous" description="Commanded speed (clamped to 0..5 m/s)">
      <Real unit="m/s" start="1.5"/>
    </ScalarVariable>
    <!-- 3 --><ScalarVariable name="pos_east" valueReference="2" causality="output" variability="continuous" initial="calculated" description="Position east">
      <Real unit="km"/>
    </ScalarVariable>
    <!-- 4 --><ScalarVariable name="pos_north" valueReference="3" causality="output" variability="continuous" initial="calculated" description="Position north">
      <Real unit="km"/>
    </ScalarVariable>
    <!-- 5 --><ScalarVariable name="heading" valueReference="4" causality="output" variability="continuous" initial="calculated" description="Heading, from east counter-clockwise">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- 6 --><ScalarVariable name="speed" valueReference="5" causality="output" variability="continuous" initial="calculated" description="Speed">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 7 --><ScalarVariable name="east0" valueReference="6" causality="parameter" variability="fixed" initial="exact" description="Initial position east">
      <Real unit="km" start="0"/>
    </ScalarVariable>
    <!-- 8 --><ScalarVariable name="north0" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="Initial position north">
      <Real unit="km" start="0"/>
    </ScalarVariable>
    <!-- 9 --><ScalarVariable name="heading0" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="Initial heading">
      <Real unit="rad" start="0"/>
    </ScalarVariable>
    <!-- 10 --><ScalarVariable name="speed0" valueReference="9" causality="parameter" variability="fixed" initial="exact" description="Initial speed">
      <Real unit="m/s" min="0" max="5" start="0"/>
    </ScalarVariable>
    <!-- 11 --><ScalarVariable name="T_heading" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="Heading response time constant">
      <Real unit="s" min="0.001" start="2"/>
    </ScalarVariable>
    <!-- 12 --><ScalarVariable name="T_speed" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="Speed response time constant">
      <Real unit="s" min="0.001" start="5"/>
    </ScalarVariable>
    <!-- 13 --><ScalarVariable name="fail_at_time" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="Fault injection: fmi2DoStep from t &gt;= fail_at_time returns fmi2Error (-1: never)">
      <Real unit="s" start="-1"/>
    </ScalarVariable>
    <!-- 14 --><ScalarVariable name="crash_at_time" valueReference="13" causality="parameter" variability="fixed" initial="exact" description="Fault injection: fmi2DoStep from t &gt;= crash_at_time dies with SIGSEGV (-1: never)">
      <Real unit="s" start="-1"/>
    </ScalarVariable>
    <!-- 15 --><ScalarVariable name="broken_reset" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="Fault injection: fmi2Reset returns fmi2OK but keeps the vehicle state">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- 16 --><ScalarVariable name="discard_at_time" valueReference="15" causality="parameter" variability="fixed" initial="exact" description="Fault injection: the fmi2DoStep reaching discard_at_time returns fmi2Discard with fmi2Terminated true (-1: never)">
      <Real unit="s" start="-1"/>
    </ScalarVariable>
    <!-- 17 --><ScalarVariable name="hang_at_time" valueReference="16" causality="parameter" variability="fixed" initial="exact" description="Fault injection: fmi2DoStep from t &gt;= hang_at_time never returns (-1: never)">
      <Real unit="s" start="-1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <!-- no direct feedthrough: outputs depend on the state only -->
    <Outputs>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3" dependencies="7"/>
      <Unknown index="4" dependencies="8"/>
      <Unknown index="5" dependencies="9"/>
      <Unknown index="6" dependencies="10"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
