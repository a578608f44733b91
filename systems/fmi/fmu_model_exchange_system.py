"""An FMI 2.0 or 3.0 Model Exchange FMU as a Drake system (fmpy underneath).

Continuous states, named input and output ports, parameters by name, state events through event
indicators as Drake witness functions with the FMU's event update, time events, and
completedIntegratorStep where the FMU needs it. Helpers shared with the Co-Simulation wrapper
(model description checks, variable selection, loading and freeing) live here too.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from powerassist.systems.ports import eval_input


class FmuError(RuntimeError):
    """An FMU failed: the message names the FMU, the call and the variable where known."""


def interface_attributes(path: Path, interface: str) -> dict[str, str]:
    """Attributes of ``<ModelExchange>`` or ``<CoSimulation>`` read from the XML ourselves.

    fmpy does not parse every capability flag (e.g. ``completedIntegratorStepNotNeeded``) and
    misreads FMI 3's ``providesDirectionalDerivatives``.
    """
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    node = root.find(interface)
    return dict(node.attrib) if node is not None else {}


def port_name(var: str) -> str:
    """The Drake port name of an FMU variable (non-identifier characters become ``_``)."""
    return _port_name(var)


def open_model_description(path: Path):
    """Checked model description of an FMU (FMI version read from the XML ourselves)."""
    return _open_model_description(Path(path))


def open_fmi_interface(path: Path, interface: str, who: str):
    """The checked model description of an FMI 2.0 or 3.0 FMU that has ``interface``.

    ``interface`` is ``"modelExchange"`` or ``"coSimulation"``; ``who`` names the wrapper in
    the error raised otherwise.
    """
    md = _open_model_description(path)
    if getattr(md, interface) is None:
        label = "Model Exchange" if interface == "modelExchange" else "Co-Simulation"
        raise FmuError(f"FMU {path.name}: has no {label} interface (needed by {who})")
    return md


def is_fmi3(md) -> bool:
    """Whether a model description is FMI 3.0."""
    return str(md.fmiVersion).startswith("3.")


def select_variables(path: Path, md, inputs, outputs, parameters):
    """``(variables_by_name, inputs, outputs)`` with the defaults (every input / output) and checks.

    Raises :class:`FmuError` naming the FMU for an unknown name or a non-input used as input.
    """
    by_name = {v.name: v for v in md.modelVariables}
    ins = list(
        [v.name for v in md.modelVariables if v.causality == "input"] if inputs is None else inputs
    )
    outs = list(
        [v.name for v in md.modelVariables if v.causality == "output"]
        if outputs is None
        else outputs
    )
    for n in ins + outs + list(parameters or {}):
        if n not in by_name:
            raise FmuError(f"FMU {path.name}: unknown variable {n!r}; known: {sorted(by_name)}")
    for n in ins:
        if by_name[n].causality != "input":
            raise FmuError(
                f"FMU {path.name}: {n!r} is not an input (causality {by_name[n].causality})"
            )
    return by_name, ins, outs


def load_fmu(path: Path, md, fmu_class, model_identifier: str):
    """Unzip ``path`` into a temporary folder and load its binary with ``fmu_class`` (fmpy).

    Returns ``(fmu, folder)``; on failure the folder is removed and :class:`FmuError` names
    the FMU.
    """
    tmp = tempfile.mkdtemp(prefix="powerassist_fmu_")
    try:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp)
        fmu = fmu_class(
            guid=md.guid,
            unzipDirectory=tmp,
            modelIdentifier=model_identifier,
            instanceName=path.stem,
        )
    except Exception as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise FmuError(f"FMU {path.name}: cannot load the binary for this platform: {err}") from err
    return fmu, tmp


def release_fmu(fmu, folder: str) -> None:
    """Terminate, free and unload an fmpy FMU and remove its folder, ignoring further errors.

    Used after an error too, where the first error is the one reported.
    """
    for fn in ("terminate", "freeInstance", "freeLibrary"):  # freeLibrary unloads the .so
        try:
            getattr(fmu, fn)()
        except Exception:
            pass
    shutil.rmtree(folder, ignore_errors=True)


def _port_name(var: str) -> str:
    return re.sub(r"[^0-9a-zA-Z_]", "_", var)


def _open_model_description(path: Path):
    from fmpy import read_model_description

    if not path.exists():
        raise FileNotFoundError(f"FMU {path} does not exist")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"FMU {path.name}: not a zip archive (corrupt or not an FMU)")
    import xml.etree.ElementTree as ET

    try:
        with zipfile.ZipFile(path) as zf:
            version = ET.fromstring(zf.read("modelDescription.xml")).get("fmiVersion", "?")
    except (KeyError, ET.ParseError) as err:
        raise FmuError(f"FMU {path.name}: no readable modelDescription.xml: {err}") from err
    if not version.startswith(("2.", "3.")):
        raise FmuError(f"FMU {path.name}: FMI {version} is not supported (FMI 2.0 and 3.0 are)")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as err:
        raise FmuError(f"FMU {path.name}: cannot read modelDescription.xml: {err}") from err
    return md


class FmuInstanceOwner:
    """What both FMU wrappers share: FMI calls whose errors name the FMU, and freeing.

    A subclass sets ``_path``, ``_fmu`` (fmpy object), ``_tmp`` (unzip folder) and
    ``_freed = False`` once the FMU is loaded.
    """

    def _call(self, fn: str, *args, variable: str | None = None, **kwargs):
        """Call ``fmu.fn``; on failure free the instance and raise :class:`FmuError` naming the call."""
        try:
            return getattr(self._fmu, fn)(*args, **kwargs)
        except Exception as err:
            where = f" (variable {variable!r})" if variable else ""
            self.free()
            raise FmuError(f"FMU {self._path.name}: {fn}{where} failed: {err}") from err

    def free(self) -> None:
        """Terminate and free the FMU instance and its unzipped files (safe to call twice)."""
        if getattr(self, "_freed", True):
            return
        self._freed = True
        release_fmu(self._fmu, self._tmp)

    def __del__(self):
        self.free()


class FmuModelExchangeSystem(FmuInstanceOwner, LeafSystem):
    """Run an FMI 2.0 or 3.0 Model Exchange FMU inside a Drake diagram.

    Ports
    -----
    One input port per FMU input and one output port per FMU output, named after the variable,
    in the units the FMU declares (``powerassist fmu info FMU`` lists them).

    Parameters
    ----------
    fmu_path : path-like
        The ``.fmu`` file.
    inputs, outputs : list of str, optional
        Variable names to expose as input / output ports (default: every input / output). Each
        becomes a vector port of size 1 named after the variable (non-identifier characters
        replaced by ``_``).
    parameters : dict, optional
        ``{name: value}`` set before initialisation.

    Notes
    -----
    State events: each event indicator is a witness function (crossing zero either way); when it
    triggers, the FMU's event mode updates its states (``fmi2NewDiscreteStates``) and the new
    continuous states are written back into the Context. Every non-OK FMI status raises
    :class:`FmuError` naming the FMU and the call. The instance is freed when the system is
    garbage-collected or :meth:`free` is called.

    Time events (``nextEventTime`` from the event iteration) trigger a witness on the next
    event time; an FMU that announces none at initialisation is treated as having none.
    Witness functions need the context's accuracy: ``context.SetAccuracy(...)``. The output
    ``fmu_state`` gives the continuous states in the FMU's order.
    """

    def __init__(self, fmu_path, inputs=None, outputs=None, parameters=None):
        super().__init__()
        from powerassist.systems.fmi.fmi_versions import fmpy_class

        self._path = Path(fmu_path)
        md = open_fmi_interface(self._path, "modelExchange", "FmuModelExchangeSystem")
        self._md = md
        self._vars, self._inputs, self._outputs = select_variables(
            self._path, md, inputs, outputs, parameters
        )
        self._fmu, self._tmp = load_fmu(
            self._path,
            md,
            fmpy_class(md.fmiVersion, "modelExchange"),
            md.modelExchange.modelIdentifier,
        )
        self._freed = False
        self._call("instantiate")
        self._call("setupExperiment", startTime=0.0)
        for name, value in (parameters or {}).items():
            self._call("setReal", [self._vars[name].valueReference], [float(value)], variable=name)
        self._call("enterInitializationMode")
        self._call("exitInitializationMode")
        info = self._event_iteration()
        self._call("enterContinuousTimeMode")
        t_next = float(info[5]) if info[4] else float("inf")
        self._nx = md.numberOfContinuousStates
        self._nz = md.numberOfEventIndicators
        x0 = self._get_states() if self._nx else np.zeros(0)
        self._state = (
            self.DeclareContinuousState(BasicVector(x0), 0, 0, self._nx) if self._nx else None
        )
        # the next time event (s; inf if none), kept in the Context
        self._t_next = self.DeclareAbstractState(AbstractValue.Make(t_next))
        self._in_ports = {n: self.DeclareVectorInputPort(_port_name(n), 1) for n in self._inputs}
        deps = self._output_dependencies()
        self._deps = {
            n: [i for i in deps.get(n, self._inputs) if i in self._in_ports] for n in self._outputs
        }
        for n in self._outputs:
            tickets = {self.time_ticket(), self.all_state_ticket()}
            for i in deps.get(n, self._inputs):  # no dependency list: every input (conservative)
                if i in self._in_ports:
                    tickets.add(self.input_port_ticket(self._in_ports[i].get_index()))
            self.DeclareVectorOutputPort(
                _port_name(n),
                1,
                lambda c, o, n=n: o.SetAtIndex(0, self._get(c, n)),
                prerequisites_of_calc=tickets,
            )
        self._witnesses = [
            self.MakeWitnessFunction(
                f"{self._path.stem} event indicator {i}",
                WitnessFunctionDirection.kCrossesZero,
                lambda c, i=i: float(self._indicators(c)[i]),
                UnrestrictedUpdateEvent(self._on_event),
            )
            for i in range(self._nz)
        ]
        if np.isfinite(t_next):
            # time events: a witness on the next event time kept in the Context (an FMU that
            # announces no time event at initialisation gets none; see Notes)
            self._witnesses.append(
                self.MakeWitnessFunction(
                    f"{self._path.stem} time event",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    lambda c: min(
                        c.get_abstract_state(self._t_next).get_value() - c.get_time(), 1e30
                    ),
                    UnrestrictedUpdateEvent(self._on_event),
                )
            )
        if self._nx:
            self.DeclareStateOutputPort("fmu_state", self._state)
        # completedIntegratorStep after every step (it may ask for an event iteration), unless
        # the FMU does not need it (FMI 2.0: completedIntegratorStepNotNeeded; FMI 3.0:
        # needsCompletedIntegratorStep; both read from the XML ourselves)
        flags = interface_attributes(self._path, "ModelExchange")
        if is_fmi3(md):  # FMI 3.0 says it positively, default false
            needed = flags.get("needsCompletedIntegratorStep", "false").lower() == "true"
        else:
            needed = flags.get("completedIntegratorStepNotNeeded", "false").lower() != "true"
        self.needs_completed_integrator_step = needed
        if needed:
            self.DeclarePerStepUnrestrictedUpdateEvent(self._on_step)
        self._xbuf = (ctypes.c_double * max(self._nx, 1))()
        self._dxbuf = (ctypes.c_double * max(self._nx, 1))()
        self._in_vrs = {n: self._vars[n].valueReference for n in self._inputs}
        self._fast = self._fast_calls(is_fmi3(md))

    def _event_iteration(self):
        self._call("enterEventMode")
        while True:
            info = self._call("newDiscreteStates")
            if info[1]:  # terminateSimulation
                raise FmuError(f"FMU {self._path.name}: requested termination in event mode")
            if not info[0]:  # newDiscreteStatesNeeded
                return info

    @property
    def provides_directional_derivative(self) -> bool:
        """``providesDirectionalDerivative`` of the ME interface, read from the XML ourselves."""
        flags = interface_attributes(self._path, "ModelExchange")
        return (
            flags.get(
                "providesDirectionalDerivative",
                flags.get("providesDirectionalDerivatives", "false"),
            ).lower()
            == "true"
        )

    def _require_directional_derivative(self) -> None:
        if not self.provides_directional_derivative:
            raise FmuError(f"FMU {self._path.name}: does not provide directional derivatives")

    def directional_derivative(self, context, unknowns, knowns, seed) -> np.ndarray:
        """``d(unknowns)/d(knowns) . seed`` from ``fmi2GetDirectionalDerivative`` at ``context``.

        Variables by name (e.g. ``["der(v)"]`` with respect to ``["v"]``).

        Raises
        ------
        FmuError
            If the FMU does not provide directional derivatives, or a name is unknown.
        """
        self._require_directional_derivative()
        for n in [*unknowns, *knowns]:
            if n not in self._vars:
                raise FmuError(f"FMU {self._path.name}: unknown variable {n!r}")
        self._sync(context)
        vu = [self._vars[n].valueReference for n in unknowns]
        vk = [self._vars[n].valueReference for n in knowns]
        return np.array(
            self._call("getDirectionalDerivative", vu, vk, [float(v) for v in seed]), dtype=float
        )

    def jacobians(self, context):
        """``(A, B, C, D)`` at ``context`` from the FMU's directional derivatives.

        ``x' = A x + B u`` and ``y = C x + D u`` with ``u`` the input ports and ``y`` the output
        ports in port order (the variables, then ``fmu_state``, whose rows are the identity).
        One ``getDirectionalDerivative`` call per state and input.

        Raises
        ------
        FmuError
            If the FMU does not provide directional derivatives.
        """
        self._require_directional_derivative()
        ders = [u.variable for u in self._md.derivatives]
        states = [v.derivative for v in ders]
        if any(s is None for s in states):
            raise FmuError(f"FMU {self._path.name}: a derivative does not name its state")
        knowns = [s.valueReference for s in states] + [
            self._vars[n].valueReference for n in self._inputs
        ]
        unknowns = [v.valueReference for v in ders] + [
            self._vars[n].valueReference for n in self._outputs
        ]
        self._sync(context)
        J = np.zeros((len(unknowns), len(knowns)))
        for j, vr in enumerate(knowns):
            J[:, j] = self._call("getDirectionalDerivative", unknowns, [vr], [1.0])
        if not np.all(np.isfinite(J)):
            raise FmuError(
                f"FMU {self._path.name}: getDirectionalDerivative returned non-finite values at t = {context.get_time():.6g} s"
            )
        nx = self._nx
        A, B, C, D = J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:]
        if nx:  # the fmu_state port
            C = np.vstack([C, np.eye(nx)])
            D = np.vstack([D, np.zeros((nx, len(self._inputs)))])
        return A, B, C, D

    def _output_dependencies(self) -> dict[str, list[str]]:
        """Inputs each output depends on, from ``<ModelStructure><Outputs>`` (where listed)."""
        out = {}
        for unknown in self._md.outputs or []:
            if unknown.dependencies is None:  # not listed: depends on everything
                continue
            out[unknown.variable.name] = [
                d.name for d in unknown.dependencies if d.causality == "input"
            ]
        return out

    def set_continuous_state(self, context, x) -> None:
        """Set the FMU's continuous states (they are this system's Drake state) in ``context``."""
        x = np.asarray(x, dtype=float).reshape(self._nx)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"FMU {self._path.name}: states must be finite; got {x}")
        context.get_mutable_continuous_state_vector().SetFromVector(x)

    def _get_states(self) -> np.ndarray:
        buf = (ctypes.c_double * self._nx)()
        self._call("getContinuousStates", buf, self._nx)
        return np.array(buf[:], dtype=float)

    def _array_call(self, fn: str, n: int) -> np.ndarray:
        buf = (ctypes.c_double * n)()
        self._call(fn, buf, n)
        return np.array(buf[:], dtype=float)

    # ---- evaluation --------------------------------------------------------------------
    def _sync(self, context, inputs=None):
        """Push time, states and ``inputs`` (default: all) of ``context`` into the FMU."""
        self._call("setTime", float(context.get_time()))
        if self._nx:
            x = context.get_continuous_state_vector().CopyToVector()
            self._xbuf[: self._nx] = x.tolist()
            self._call("setContinuousStates", self._xbuf, self._nx)
        names = self._inputs if inputs is None else inputs
        if names:
            vrs = [self._in_vrs[n] for n in names]
            vals = []
            for n in names:
                port = self._in_ports[n]
                try:
                    v = float(port.Eval(context)[0])
                except RuntimeError:  # unconnected: let eval_input say so clearly
                    v = float(eval_input(self, port, context)[0])
                if not math.isfinite(v):
                    raise ValueError(
                        f"FMU {self._path.name}: input {n!r} is not finite at t = {context.get_time():.6g} s: {v}"
                    )
                vals.append(v)
            self._call("setReal", vrs, vals)

    def _get(self, context, name):
        self._sync(context, self._deps[name])  # only the inputs this output depends on
        v = self._call("getReal", [self._vars[name].valueReference], variable=name)[0]
        if not np.isfinite(v):
            raise FmuError(
                f"FMU {self._path.name}: output {name!r} is not finite at t = {context.get_time():.6g} s"
            )
        return v

    def _indicators(self, context):
        self._sync(context)
        return self._array_call("getEventIndicators", self._nz)

    def _fast_calls(self, fmi3: bool):
        """The raw FMI functions of the derivative evaluation (fmpy's ctypes pointers), or None.

        The hot path of a simulation calls them directly, without fmpy's Python wrappers; any
        status above warning falls back to the wrapped calls, which raise the named error.
        """
        names = (
            (
                "fmi3SetTime",
                "fmi3SetContinuousStates",
                "fmi3SetFloat64",
                "fmi3GetContinuousStateDerivatives",
            )
            if fmi3
            else ("fmi2SetTime", "fmi2SetContinuousStates", "fmi2SetReal", "fmi2GetDerivatives")
        )
        funcs = getattr(self._fmu, "_functions", {})
        if not all(n in funcs for n in names):
            return None
        n_in = len(self._inputs)
        self._in_vr_buf = (ctypes.c_uint * max(n_in, 1))(*[self._in_vrs[n] for n in self._inputs])
        self._in_buf = (ctypes.c_double * max(n_in, 1))()
        self._xview = np.ctypeslib.as_array(self._xbuf)
        self._dxview = np.ctypeslib.as_array(self._dxbuf)
        return (fmi3, *(funcs[n] for n in names))

    def _derivatives_fast(self, context) -> bool:
        fmi3, set_time, set_x, set_real, get_dx = self._fast
        c = self._fmu.component
        if set_time(c, float(context.get_time())) > 1:
            return False
        if self._nx:
            self._xview[: self._nx] = context.get_continuous_state_vector().CopyToVector()
            if set_x(c, self._xbuf, self._nx) > 1:
                return False
        if self._inputs:
            for k, n in enumerate(self._inputs):
                try:
                    v = float(self._in_ports[n].Eval(context)[0])
                except RuntimeError:  # unconnected: the slow path says so clearly
                    return False
                if not math.isfinite(v):
                    return False  # the slow path names the input
                self._in_buf[k] = v
            n_in = len(self._inputs)
            args = (c, self._in_vr_buf, n_in, self._in_buf) + ((n_in,) if fmi3 else ())
            if set_real(*args) > 1:
                return False
        return get_dx(c, self._dxbuf, self._nx) <= 1

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._fast is None or not self._derivatives_fast(context):
            self._sync(context)  # the wrapped calls: they raise errors naming the call
            self._call("getDerivatives", self._dxbuf, self._nx)
        dx = np.array(self._dxbuf[: self._nx], dtype=float)
        if not np.all(np.isfinite(dx)):
            raise FmuError(
                f"FMU {self._path.name}: getDerivatives returned non-finite values at t = {context.get_time():.6g} s"
            )
        derivatives.get_mutable_vector().SetFromVector(dx)

    def DoGetWitnessFunctions(self, context):
        return self._witnesses

    def _on_event(self, context, event, state):
        self._sync(context)
        info = self._event_iteration()
        self._call("enterContinuousTimeMode")
        if self._nx:
            state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(
                self._get_states()
            )
        state.get_mutable_abstract_state(self._t_next).set_value(
            float(info[5]) if info[4] else float("inf")
        )
        return EventStatus.Succeeded()

    def _on_step(self, context, state):
        if context.get_time() <= 0.0:
            return EventStatus.DidNothing()
        self._sync(context)
        enter, terminate = self._call("completedIntegratorStep")
        if terminate:
            raise FmuError(
                f"FMU {self._path.name}: requested termination at t = {context.get_time():.6g} s"
            )
        if enter:
            return self._on_event(context, None, state)
        return EventStatus.DidNothing()
