<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="FspacDoor" guid="{5b0c7f44-1d7e-4f57-9d1b-0a6f2f3c1d00}"
  description="FSPAC door apparatus (thesis ch. 4): door, rail-and-link drive, friction. rail_offset &lt; 0: linear motor (x rail); &gt;= 0: ballscrew (y rail)" generationTool="powerassist" numberOfEventIndicators="0">
  <ModelExchange completedIntegratorStepNotNeeded="true" modelIdentifier="door" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
    <SourceFiles><File name="model.c"/><File name="fmi2_framework.c"/></SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="door" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
    <SourceFiles><File name="model.c"/><File name="fmi2_framework.c"/></SourceFiles>
  </CoSimulation>
  <UnitDefinitions><Unit name="N"/><Unit name="N.m"/><Unit name="N.m.s/rad"/><Unit name="N.s/m"/><Unit name="kg"/><Unit name="kg.m2"/><Unit name="m"/><Unit name="m/s"/><Unit name="rad"/><Unit name="rad/s"/><Unit name="rad/s2"/></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3" tolerance="1e-6" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="theta" valueReference="0" causality="local" variability="continuous" initial="exact"><Real unit="rad" start="1.0908307824964558"/></ScalarVariable>
    <ScalarVariable name="der(theta)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s" derivative="1"/></ScalarVariable>
    <ScalarVariable name="omega" valueReference="2" causality="local" variability="continuous" initial="exact"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="der(omega)" valueReference="3" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s2" derivative="3"/></ScalarVariable>
    <ScalarVariable name="actuator_force" valueReference="4" causality="input" variability="continuous"><Real unit="N" start="0"/></ScalarVariable>
    <ScalarVariable name="external_torque" valueReference="5" causality="input" variability="continuous"><Real unit="N.m" start="0"/></ScalarVariable>
    <ScalarVariable name="door_angle" valueReference="6" causality="output" variability="continuous" initial="calculated"><Real unit="rad"/></ScalarVariable>
    <ScalarVariable name="door_velocity" valueReference="7" causality="output" variability="continuous" initial="calculated"><Real unit="rad/s"/></ScalarVariable>
    <ScalarVariable name="slider_position" valueReference="8" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="drive_torque" valueReference="9" causality="output" variability="continuous" initial="calculated"><Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="door_inertia" valueReference="10" causality="parameter" variability="fixed" initial="exact"><Real unit="kg.m2" start="5.0"/></ScalarVariable>
    <ScalarVariable name="hinge_damping" valueReference="11" causality="parameter" variability="fixed" initial="exact"><Real unit="N.m.s/rad" start="0.5"/></ScalarVariable>
    <ScalarVariable name="moving_mass" valueReference="12" causality="parameter" variability="fixed" initial="exact"><Real unit="kg" start="3.0"/></ScalarVariable>
    <ScalarVariable name="viscous" valueReference="13" causality="parameter" variability="fixed" initial="exact"><Real unit="N.s/m" start="20.0"/></ScalarVariable>
    <ScalarVariable name="coulomb" valueReference="14" causality="parameter" variability="fixed" initial="exact"><Real unit="N" start="4.0"/></ScalarVariable>
    <ScalarVariable name="static" valueReference="15" causality="parameter" variability="fixed" initial="exact"><Real unit="N" start="6.0"/></ScalarVariable>
    <ScalarVariable name="stribeck_velocity" valueReference="16" causality="parameter" variability="fixed" initial="exact"><Real unit="m/s" start="0.0005"/></ScalarVariable>
    <ScalarVariable name="smoothing_velocity" valueReference="17" causality="parameter" variability="fixed" initial="exact"><Real unit="m/s" start="5e-05"/></ScalarVariable>
    <ScalarVariable name="l1" valueReference="18" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="0.3"/></ScalarVariable>
    <ScalarVariable name="l2" valueReference="19" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="0.6"/></ScalarVariable>
    <ScalarVariable name="rail_offset" valueReference="20" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="-0.2"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="7" dependencies="1"/><Unknown index="8" dependencies="3"/><Unknown index="9" dependencies="1"/><Unknown index="10" dependencies="1 5"/></Outputs>
    <Derivatives><Unknown index="2"/><Unknown index="4"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/><Unknown index="4"/><Unknown index="7"/><Unknown index="8"/><Unknown index="9"/><Unknown index="10"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
