<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TwoLinkArm" guid="{a3f1c2d4-7b6e-4e2a-8c19-52d0b7e6f300}"
  description="Two-link planar arm of the infinity-norm and NLPDC papers (powerassist)" generationTool="powerassist" numberOfEventIndicators="0">
  <ModelExchange completedIntegratorStepNotNeeded="true" modelIdentifier="two_link_arm" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
    <SourceFiles><File name="model.c"/><File name="fmi2_framework.c"/></SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="two_link_arm" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
    <SourceFiles><File name="model.c"/><File name="fmi2_framework.c"/></SourceFiles>
  </CoSimulation>
  <UnitDefinitions><Unit name="N.m"/><Unit name="N.m.s/rad"/><Unit name="kg"/><Unit name="kg.m2"/><Unit name="m"/><Unit name="m/s"/><Unit name="rad"/><Unit name="rad/s"/><Unit name="rad/s2"/></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3" tolerance="1e-8" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="q1" valueReference="0" causality="local" variability="continuous" initial="exact"><Real unit="rad" start="0"/></ScalarVariable>
    <ScalarVariable name="der(q1)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s" derivative="1"/></ScalarVariable>
    <ScalarVariable name="q2" valueReference="2" causality="local" variability="continuous" initial="exact"><Real unit="rad" start="1.5707963267948966"/></ScalarVariable>
    <ScalarVariable name="der(q2)" valueReference="3" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s" derivative="3"/></ScalarVariable>
    <ScalarVariable name="qd1" valueReference="4" causality="local" variability="continuous" initial="exact"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="der(qd1)" valueReference="5" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s2" derivative="5"/></ScalarVariable>
    <ScalarVariable name="qd2" valueReference="6" causality="local" variability="continuous" initial="exact"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="der(qd2)" valueReference="7" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s2" derivative="7"/></ScalarVariable>
    <ScalarVariable name="T1" valueReference="8" causality="input" variability="continuous"><Real unit="N.m" start="0"/></ScalarVariable>
    <ScalarVariable name="T2" valueReference="9" causality="input" variability="continuous"><Real unit="N.m" start="0"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="10" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="11" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="xdot" valueReference="12" causality="output" variability="continuous" initial="calculated"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="ydot" valueReference="13" causality="output" variability="continuous" initial="calculated"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="l1" valueReference="14" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="1"/></ScalarVariable>
    <ScalarVariable name="l2" valueReference="15" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="1"/></ScalarVariable>
    <ScalarVariable name="m1" valueReference="16" causality="parameter" variability="fixed" initial="exact"><Real unit="kg" start="5"/></ScalarVariable>
    <ScalarVariable name="m2" valueReference="17" causality="parameter" variability="fixed" initial="exact"><Real unit="kg" start="5"/></ScalarVariable>
    <ScalarVariable name="com1" valueReference="18" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="0.5"/></ScalarVariable>
    <ScalarVariable name="com2" valueReference="19" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="0.5"/></ScalarVariable>
    <ScalarVariable name="inertia1" valueReference="20" causality="parameter" variability="fixed" initial="exact"><Real unit="kg.m2" start="1.6666666666666667"/></ScalarVariable>
    <ScalarVariable name="inertia2" valueReference="21" causality="parameter" variability="fixed" initial="exact"><Real unit="kg.m2" start="1.6666666666666667"/></ScalarVariable>
    <ScalarVariable name="damping1" valueReference="22" causality="parameter" variability="fixed" initial="exact"><Real unit="N.m.s/rad" start="0"/></ScalarVariable>
    <ScalarVariable name="damping2" valueReference="23" causality="parameter" variability="fixed" initial="exact"><Real unit="N.m.s/rad" start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="11" dependencies="1 3"/><Unknown index="12" dependencies="1 3"/><Unknown index="13" dependencies="1 3 5 7"/><Unknown index="14" dependencies="1 3 5 7"/></Outputs>
    <Derivatives><Unknown index="2"/><Unknown index="4"/><Unknown index="6"/><Unknown index="8"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/><Unknown index="4"/><Unknown index="6"/><Unknown index="8"/><Unknown index="11"/><Unknown index="12"/><Unknown index="13"/><Unknown index="14"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
