<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ResetDecay" guid="{0d3b9a2e-6c1f-4b8e-9a57-3e2c1b0f7a11}"
  description="x' = -k x with a time event resetting x every period (powerassist test FMU)" generationTool="powerassist" numberOfEventIndicators="0">
  <ModelExchange completedIntegratorStepNotNeeded="true" modelIdentifier="reset_decay" canGetAndSetFMUstate="true" canSerializeFMUstate="true">
    <SourceFiles><File name="model.c"/><File name="fmi2_framework.c"/></SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="reset_decay" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true">
    <SourceFiles><File name="model.c"/><File name="fmi2_framework.c"/></SourceFiles>
  </CoSimulation>
  <DefaultExperiment startTime="0" stopTime="3" tolerance="1e-8"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="period" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/></Outputs>
    <Derivatives><Unknown index="2"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
