<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="3.0"
  modelName="StrictEvents"
  description="powerassist test FMU: a state event and a time event, a discrete-time input, an Int32 output, an array input; strict about call order and modes"
  generationTool="powerassist (on the Reference FMUs' framework)"
  instantiationToken="{6f1c2a8e-powerassist-strict-events-0001}">

  <ModelExchange modelIdentifier="StrictEvents" canGetAndSetFMUState="true" canSerializeFMUState="true"/>

  <CoSimulation modelIdentifier="StrictEvents" canGetAndSetFMUState="true" canSerializeFMUState="true"
    canHandleVariableCommunicationStepSize="true" fixedInternalStepSize="1e-3"/>

  <DefaultExperiment startTime="0" stopTime="3" stepSize="1e-2"/>

  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" causality="output" variability="continuous" initial="exact" start="1" reinit="true"/>
    <Float64 name="der(x)" valueReference="2" causality="local" variability="continuous" initial="calculated" derivative="1"/>
    <Float64 name="u" valueReference="3" causality="input" variability="continuous" start="0 0 0">
      <Dimension start="3"/>
    </Float64>
    <Float64 name="d" valueReference="4" causality="input" variability="discrete" start="0"/>
    <Float64 name="k" valueReference="5" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="threshold" valueReference="6" causality="parameter" variability="fixed" start="0.5"/>
    <Float64 name="period" valueReference="7" causality="parameter" variability="fixed" start="0.5"/>
    <Int32 name="ticks" valueReference="8" causality="output" variability="discrete" initial="exact" start="0"/>
    <Int32 name="resets" valueReference="9" causality="output" variability="discrete" initial="exact" start="0"/>
  </ModelVariables>

  <ModelStructure>
    <Output valueReference="1" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
    <Output valueReference="9" dependencies=""/>
    <ContinuousStateDerivative valueReference="2" dependencies="1 3 4 5"/>
    <InitialUnknown valueReference="2" dependencies="1 3 4 5"/>
    <EventIndicator valueReference="1"/>
  </ModelStructure>

</fmiModelDescription>
